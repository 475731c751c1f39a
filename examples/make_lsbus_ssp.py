"""Write examples/lsbus_reference.ssp: the demo's robot with its encoders and odometry on a simulated CAN bus.

The closed loop of ``wmr-fmu demo`` (Trajectory -> WheelSpeedPI -> DCMotor -> DiffDriveDynamics) turns
the wheels; ``WheelEncoderCan`` sends their counts as WMR_ENC_01 frames every 10 ms through the ``CanBus``
bus simulation FMU (500 kbit/s) to ``DiffDriveOdometryCan``, which estimates the pose; the plain
``DiffDriveOdometry`` on ``WheelEncoder`` counts of the same wheels runs beside it for comparison.
Every FMU is a native FMI 3 build (built first if needed). Run it with:

    python examples/make_lsbus_ssp.py [--out examples/lsbus_reference.ssp]
    co-sim run examples/lsbus_reference.ssp --out out/lsbus.csv
    can-bridge hil examples/lsbus_reference.ssp --lsbus bus --channel vcan0     # the frames on a bus
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from co_sim.ssp import export_ssp
from co_sim.system import System
from wmr_fmu.apps.demo import ENCODER, MOTOR, PATH, PI, ROBOT

NAMES = ("Trajectory", "WheelSpeedPI", "DCMotor", "DiffDriveDynamics", "WheelEncoderCan", "CanBus",
         "DiffDriveOdometryCan", "WheelEncoder", "DiffDriveOdometry")
STEP = 1e-2  # [s] base step: the encoder's frame cycle; the bus's frame events fall between


def fmus(platforms=None) -> dict[str, Path]:
    from wmr_fmu.native import build
    return {n: build.build_one(n, 3, platforms=platforms) for n in NAMES}


def lsbus_system(paths: dict[str, Path]) -> System:
    s = System("wmr_lsbus_reference")
    s.add_fmu("traj", paths["Trajectory"], parameters=dict(r=ROBOT["r"], L=ROBOT["b"], **PATH))
    for side in "LR":
        s.add_fmu(f"pi_{side}", paths["WheelSpeedPI"], parameters=PI)
        s.add_fmu(f"motor_{side}", paths["DCMotor"], parameters=MOTOR)
    s.add_fmu("robot", paths["DiffDriveDynamics"], parameters=ROBOT)
    s.add_fmu("enc", paths["WheelEncoderCan"], parameters=dict(cpr=ENCODER["cpr"]))
    s.add_fmu("bus", paths["CanBus"], parameters=dict(bit_rate=500000))
    s.add_fmu("odo", paths["DiffDriveOdometryCan"], parameters=dict(r=ROBOT["r"], L=ROBOT["b"], **ENCODER))
    for side in "LR":
        s.add_fmu(f"enc_{side}", paths["WheelEncoder"], parameters=ENCODER)
    s.add_fmu("odo_ref", paths["DiffDriveOdometry"], parameters=dict(r=ROBOT["r"], L=ROBOT["b"], **ENCODER))
    for i, side in enumerate("LR"):
        s.connect(f"traj.omega_{side}_ref", f"pi_{side}.omega_ref")
        s.connect(f"robot.omega_{side}", f"pi_{side}.omega_meas")
        s.connect(f"pi_{side}.u", f"motor_{side}.u")
        s.connect(f"robot.omega_{side}", f"motor_{side}.omega_w")
        s.connect(f"motor_{side}.tau", f"robot.tau_{side}")
        s.connect(f"robot.theta_{side}", f"enc.theta_{i}")
        s.connect(f"robot.theta_{side}", f"enc_{side}.theta")
        s.connect(f"enc_{side}.count", f"odo_ref.count_{side}")
    s.connect_bus("bus", "enc", "odo")
    s.record("robot.x", "robot.y", "robot.phi", "odo.x", "odo.y", "odo.phi", "odo.accepted", "odo.counter_gap",
             "odo_ref.x", "odo_ref.y", "odo_ref.phi", "bus.bus_load", "bus.frames_delivered", "enc.frames_sent")
    return s


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--stop", type=float, default=20.0, help="stop time [s] (default: %(default)s)")
    p.add_argument("--platforms", help="native platforms to build (default: every one with a toolchain here)")
    p.add_argument("--out", default=str(Path(__file__).resolve().parent / "lsbus_reference.ssp"))
    a = p.parse_args(argv)
    path = export_ssp(lsbus_system(fmus(a.platforms)), a.out, step=STEP, stop=a.stop, algorithm="gauss-seidel")
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
