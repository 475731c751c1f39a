"""`can-bridge hil SYSTEM.ssp`: FMUs of an SSP with their encoders and motors on a (virtual) bus.

SSP: two DCMotor, DiffDriveDynamics, two WheelEncoder (pythonfmu FMUs). The HIL
leg publishes the encoder counts; a controller on the bus sends voltage commands
(WMR_MOTOR_CMD_01, Mode 1) that drive motor_L.u / motor_R.u; a bridge on the bus
estimates the pose, compared with the dynamics' own pose from the result CSV.
"""

import csv
import math
import threading
import time
import uuid

import can
import numpy as np

from can_bridge import mapping
from wmr_fmu.apps import canbridge as cli
from can_bridge.codec import Codec
from can_bridge.runner import BridgeRunner
from co_sim.ssp import export_ssp
from co_sim.system import System
from wmr_fmu.build import build
from wmr_fmu.apps.demo import ENCODER, MOTOR, ROBOT


def test_cli_hil_runs_an_ssp_with_can_encoders_and_motor_commands(tmp_path, capsys):
    fmus = {p.stem: p for p in build(["DCMotor", "DiffDriveDynamics", "WheelEncoder"], fmi=(2,))}
    s = System("hil_cli")
    for w in "LR":
        s.add_fmu(f"motor_{w}", fmus["DCMotor"], parameters=MOTOR)
        s.add_fmu(f"enc_{w}", fmus["WheelEncoder"], parameters=ENCODER)
    s.add_fmu("robot", fmus["DiffDriveDynamics"], parameters=ROBOT)
    for w in "LR":
        s.connect(f"motor_{w}.tau", f"robot.tau_{w}")
        s.connect(f"robot.omega_{w}", f"motor_{w}.omega_w")
        s.connect(f"robot.theta_{w}", f"enc_{w}.theta")
    ssp = export_ssp(s, tmp_path / "sys.ssp", step=0.001, stop=1.0)

    ch = f"hilcli-{uuid.uuid4().hex}"
    est_map = mapping.from_dict({
        "dbc": str(mapping.DEFAULT_DBC),
        "drive": {"odometry": "DiffDriveOdometry",
                  "params": dict(r=ROBOT["r"], L=ROBOT["b"], cpr=ENCODER["cpr"], bits=ENCODER["bits"])},
        "wheel": [{"name": "L", "message": "WMR_ENC_01", "signal": "Ticks0"},
                  {"name": "R", "message": "WMR_ENC_01", "signal": "Ticks1"}],
        "message": {"WMR_ENC_01": {"counter": "Counter", "checksum": "CRC", "timestamp": "SensorTime"}},
    })
    ctrl = can.Bus(interface="virtual", channel=ch)
    cmd = Codec(est_map.db.get_message_by_name("WMR_MOTOR_CMD_01"))
    stop = threading.Event()

    def controller():
        while not stop.is_set():
            ctrl.send(cmd.frame({"Mode": 1, "Setpoint0": 6.0, "Setpoint1": 7.5}))
            stop.wait(0.01)

    th = threading.Thread(target=controller)
    out = tmp_path / "res.csv"
    runner = BridgeRunner(est_map, {"interface": "virtual", "channel": ch}, coalesce=False, heartbeat=False)
    with runner:
        th.start()
        rc = cli.main(["hil", str(ssp), "--interface", "virtual", "--channel", ch,
                       "--encoder", "enc_L.count", "--encoder", "enc_R.count",
                       "--command", "motor_L.u", "--command", "motor_R.u", "--out", str(out)])
        stop.set(), th.join()
        end = time.monotonic() + 5
        while runner.bridge.counters.accepted < 100 and time.monotonic() < end:
            time.sleep(0.005)
    ctrl.shutdown()
    assert rc == 0
    text = capsys.readouterr().out
    assert "hil: 100 encoder frames" in text and "deadline misses" in text

    with open(out) as f:
        rows = list(csv.reader(f))
    head = [h.split(" ")[0] for h in rows[0]]
    data = np.array([[float(v) for v in r] for r in rows[1:]])
    col = {h: data[:, i] for i, h in enumerate(head)}
    # the commands are on the HIL outputs that feed motor_L.u / motor_R.u, in voltage mode
    assert (col["can.setpoint_L"][-1], col["can.setpoint_R"][-1], col["can.mode"][-1]) == (6.0, 7.5, 1)
    assert col["robot.v"][-1] > 0 and col["robot.omega_R"][-1] > col["robot.omega_L"][-1] > 0
    assert runner.bridge.counters.accepted == 100 and runner.bridge.counters.bad_checksum == 0
    # the estimate over CAN follows the dynamics' pose at the last encoder frame (t = 0.99 s)
    i = int(np.argmin(np.abs(col["time"] - 0.99)))
    true = np.array([col["robot.x"][i], col["robot.y"][i], col["robot.phi"][i]])
    pose = runner.bridge.pose
    assert np.hypot(*true[:2]) > 0.05  # it moved
    res = 2 * math.pi * ROBOT["r"] / ENCODER["cpr"]  # one count of wheel travel [m]
    # count quantisation: a few counts of travel, plus the heading error of a few counts times the path
    s_path = np.hypot(*true[:2])
    assert np.hypot(*(pose[:2] - true[:2])) < 4 * res * (1 + s_path / ROBOT["b"])
    assert abs(pose[2] - true[2]) < 4 * res / ROBOT["b"]
