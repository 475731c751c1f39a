"""HIL: a co_sim system whose encoders and motors talk over a virtual CAN bus, paced in real time.

Plant (Python component, test-side): wheel angles integrate the set-points, the
docs/models.md §11 encoder counts them, the pose is the diff drive's exact arc.
On the bus: a controller sends WMR_MOTOR_CMD_01 (8, 12 rad/s) every 10 ms and the
bridge estimates the pose from the HIL's encoder frames.
"""

import math
import threading
import time
import uuid

import can
import numpy as np

from can_bridge import mapping
from can_bridge.codec import Codec
from can_bridge.hil import CanHil
from can_bridge.runner import BridgeRunner
from co_sim.component import Component, Variable
from co_sim.system import System
from wmr_fmu.models.diffdrive import DiffDrive
from wmr_fmu.models.odometry import DiffDriveOdometry
from wmr_fmu.models.sensors import WheelEncoder

R, L, CPR = 0.05, 0.3, 4096


class Plant(Component):
    def __init__(self):
        self.name = "plant"
        self.variables = {
            "omega_L": Variable("omega_L", "input", unit="rad/s"), "omega_R": Variable("omega_R", "input", unit="rad/s"),
            "count_L": Variable("count_L", "output", "Integer", depends_on=()),
            "count_R": Variable("count_R", "output", "Integer", depends_on=()),
            **{k: Variable(k, "output", depends_on=()) for k in ("x", "y", "phi")},
        }
        self.drive, self.enc = DiffDrive(R, L), WheelEncoder(CPR, 16)

    def setup(self, start_time, stop_time=None):
        self.theta = np.array([0.3, 0.1])
        self.q = np.zeros(3)
        self._out()

    def _out(self):
        c = self.enc.count(self.theta)
        self.set_output("count_L", c[0]), self.set_output("count_R", c[1])
        for i, k in enumerate("x y phi".split()):
            self.set_output(k, self.q[i])

    def do_step(self, t, h):
        w = np.array([self.input("omega_L"), self.input("omega_R")])
        self.q = self.drive.step(self.q, w[0], w[1], T=h)
        self.theta = self.theta + w * h
        self._out()


def test_hil_loop_over_virtual_bus_tracks_the_plant():
    bm = mapping.load(mapping.builtin("diffdrive"))
    ch = f"hil-{uuid.uuid4().hex}"
    ctrl_bus = can.Bus(interface="virtual", channel=ch)
    cmd = Codec(bm.db.get_message_by_name("WMR_MOTOR_CMD_01"))
    stop = threading.Event()

    def controller():
        while not stop.is_set():
            ctrl_bus.send(cmd.frame({"Mode": 0, "Setpoint0": 8.0, "Setpoint1": 12.0}, timestamp=time.time()))
            stop.wait(0.01)

    s = System("hil")
    plant = s.add_component(Plant())
    hil = s.add_component(CanHil("can", bm, config={"interface": "virtual", "channel": ch}))
    for w in "LR":
        s.connect(f"plant.count_{w}", f"can.count_{w}")
        s.connect(f"can.setpoint_{w}", f"plant.omega_{w}")
    s.record("plant.x", "plant.y", "plant.phi", "can.setpoint_L", "can.setpoint_R", "can.deadline_misses")
    runner = BridgeRunner(bm, {"interface": "virtual", "channel": ch}, coalesce=False, heartbeat=False)
    th = threading.Thread(target=controller)
    with runner:
        th.start()
        t0 = time.perf_counter()
        res = s.run(1.0, 0.002)
        took = time.perf_counter() - t0
        stop.set(), th.join()
        end = time.monotonic() + 5
        while runner.bridge.counters.accepted < len(hil.sent) and time.monotonic() < end:
            time.sleep(0.005)
    ctrl_bus.shutdown()
    rep = hil.report()

    assert took > 0.95  # paced to the wall clock (never faster)
    assert rep["frames_sent"] == len(hil.sent) == 100  # 1 s at the DBC's 10 ms cycle
    np.testing.assert_allclose([r[0] for r in hil.sent], np.arange(100) * 0.01, atol=1e-9)
    # commands reached the plant inputs
    assert res["can.setpoint_L"][-1] == 8.0 and res["can.setpoint_R"][-1] == 12.0
    assert rep["command_frames"] > 20 and rep["command_rejected"] == 0
    # each applied command has a latency; frames arriving after the last step are never applied
    assert rep["command_frames"] - 2 <= rep["command_latency"]["n"] <= rep["command_frames"]
    assert 0 < rep["command_latency"]["p50"] <= rep["command_latency"]["p99"] < 0.5
    assert rep["deadline_misses"] == res["can.deadline_misses"][-1] >= 0
    # estimate over CAN = estimate from the sent counts without CAN
    ref = DiffDriveOdometry(R, L, CPR, 16)
    for _, cL, cR in hil.sent:
        ref.update((cL, cR))
    assert runner.bridge.counters.accepted == 100
    np.testing.assert_allclose(runner.bridge.pose, ref.pose, atol=1e-12)
    # and it tracks the plant's true pose at the last frame (t = 0.99 s) to count resolution
    i = int(np.argmin(np.abs(res.time - 0.99)))
    true = np.array([res["plant.x"][i], res["plant.y"][i], res["plant.phi"][i]])
    assert np.linalg.norm(runner.bridge.pose[:2] - true[:2]) < 2e-3
    assert abs(runner.bridge.pose[2] - true[2]) < 2 * (2 * math.pi * R / CPR) / L
    assert np.linalg.norm(true[:2]) > 0.2  # the robot did move
