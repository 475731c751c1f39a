"""Trajectory: a reference path with the inverse kinematics of a chosen drive (docs/models.md §5).

The references come from ``wmr_fmu.models.paths.Trajectory``; output ``<u>_ref`` feeds
input ``<u>`` of the chosen drive's FMU. Outputs the chosen drive does not set are 0.0.
"""

from wmr_fmu.fmi.definition import Adapter as _Adapter
from wmr_fmu.fmi.definition import Definition, enum_parameter, output, parameter
from wmr_fmu.models.ackermann import Ackermann
from wmr_fmu.models.bicycle import BicycleFront, BicycleRear, BicycleSteerRate, Tricycle
from wmr_fmu.models.diffdrive import DiffDrive
from wmr_fmu.models.omni import Mecanum, Omni
from wmr_fmu.models.paths import Trajectory
from wmr_fmu.models.tracked import Tracked
from wmr_fmu.models.unicycle import Unicycle

DRIVES = ("diffdrive", "unicycle", "bicycle_front", "bicycle_rear", "bicycle_steer_rate", "tricycle",
          "ackermann", "mecanum", "omni3", "tracked")
PATH_OUT = ("x_ref", "y_ref", "phi_ref", "v_ref", "omega_ref", "kappa_ref")

MAKE = {
    "diffdrive": lambda p: DiffDrive(r=p["r"], L=p["L"]),
    "unicycle": lambda p: Unicycle(),
    "bicycle_front": lambda p: BicycleFront(d=p["d"]),
    "bicycle_rear": lambda p: BicycleRear(d=p["d"], alpha_max=p["alpha_max"]),
    "bicycle_steer_rate": lambda p: BicycleSteerRate(d=p["d"], alpha_max=p["alpha_max"]),
    "tricycle": lambda p: Tricycle(d=p["d"], l=p["l"], r=p["r"], drive=p["tricycle_drive"],
                                   alpha_max=p["alpha_max"]),
    "ackermann": lambda p: Ackermann(d=p["d"], l=p["l"], r=p["r"], alpha_max=p["alpha_max"]),
    "mecanum": lambda p: Mecanum(r=p["r"], l_x=p["l_x"], l_y=p["l_y"]),
    "omni3": lambda p: Omni(r=p["r"], R_b=p["R_b"], theta_0=p["theta_0"], n=3),
    "tracked": lambda p: Tracked(r=p["r"], B=p["B"], chi=p["chi"], x_v=p["x_v"]),
}

# drive-input reference outputs: name, unit, the drives that set it
DRIVE_OUT = (
    ("omega_L_ref", "rad/s", "left wheel (diffdrive) or sprocket (tracked) speed reference",
     ("diffdrive", "tracked")),
    ("omega_R_ref", "rad/s", "right wheel (diffdrive) or sprocket (tracked) speed reference",
     ("diffdrive", "tracked")),
    ("v_s_ref", "m/s", "driving-speed reference v_s (bicycle_front: steered wheel; tricycle: per tricycle_drive)",
     ("bicycle_front", "tricycle")),
    ("v_r_ref", "m/s", "rear-wheel speed reference v_r", ("bicycle_rear",)),
    ("alpha_ref", "rad", "steering-angle reference (ackermann: virtual mean angle)",
     ("bicycle_front", "bicycle_rear", "bicycle_steer_rate", "tricycle", "ackermann")),
    ("gamma_ref", "rad/s", "steering-rate reference d(alpha)/dt", ("bicycle_steer_rate",)),
    ("omega_FL_ref", "rad/s", "front-left wheel speed reference (mecanum: its input; "
     "ackermann: the drive FMU's output omega_FL)", ("ackermann", "mecanum")),
    ("omega_FR_ref", "rad/s", "front-right wheel speed reference (mecanum: its input; "
     "ackermann: the drive FMU's output omega_FR)", ("ackermann", "mecanum")),
    ("omega_RL_ref", "rad/s", "rear-left wheel speed reference (mecanum: its input; "
     "tricycle, ackermann: the drive FMU's output omega_RL)", ("tricycle", "ackermann", "mecanum")),
    ("omega_RR_ref", "rad/s", "rear-right wheel speed reference (mecanum: its input; "
     "tricycle, ackermann: the drive FMU's output omega_RR)", ("tricycle", "ackermann", "mecanum")),
    ("omega_1_ref", "rad/s", "omni wheel 1 speed reference", ("omni3",)),
    ("omega_2_ref", "rad/s", "omni wheel 2 speed reference", ("omni3",)),
    ("omega_3_ref", "rad/s", "omni wheel 3 speed reference", ("omni3",)),
)
OUT = PATH_OUT + tuple(o[0] for o in DRIVE_OUT)


class Adapter(_Adapter):
    def build(self, p):
        size = None if p["shape"] == "line" else p["size"]
        self.model = Trajectory(p["shape"], size=size, speed=p["speed"], drive=MAKE[p["drive"]](p),
                                pose0=(p["x0"], p["y0"], p["phi0"]))
        self.omni = p["drive"] == "omni3"
        return {"t": 0.0}

    def advance(self, t, h, u):
        self.state["t"] = t + h

    def compute_outputs(self, u):
        ref = self.model.reference(self.state["t"])
        y = dict.fromkeys(OUT, 0.0)
        for k, val in ref.items():
            if self.omni and k == "omega":
                y.update(("omega_%d_ref" % (i + 1), float(w)) for i, w in enumerate(val))
            elif k.endswith("_ref"):
                y[k] = float(val)
            else:
                y[k + "_ref"] = float(val)
        if len(y) != len(OUT):
            raise RuntimeError(f"Trajectory: unexpected reference names {sorted(set(y) - set(OUT))}")
        return y


def _uses(*drives):
    return " (" + ", ".join(drives) + ")"


# one case per drive, on a lemniscate (kappa and kappa_dot vary; the Ackermann case
# saturates alpha), plus a circle turning right with the rear tricycle
DRIVE_CASES = (
    dict(drive="unicycle", shape="lemniscate", size=1.5),
    dict(drive="bicycle_front", shape="lemniscate", size=1.2, d=0.4, phi0=0.3),
    dict(drive="bicycle_rear", shape="lemniscate", size=1.0, d=0.8, alpha_max=0.5),
    dict(drive="bicycle_steer_rate", shape="lemniscate", size=1.3, d=0.7, speed=0.9),
    dict(drive="tricycle", shape="lemniscate", size=1.4, d=0.6, l=0.4, r=0.12),
    dict(drive="tricycle", tricycle_drive="rear", shape="circle", size=-2.0, d=0.9, alpha_max=0.6),
    dict(drive="ackermann", shape="lemniscate", size=4.0, speed=2.0, d=2.5, l=1.5, r=0.3, alpha_max=0.55),
    dict(drive="mecanum", shape="lemniscate", size=1.1, l_x=0.25, l_y=0.18),
    dict(drive="omni3", shape="lemniscate", size=0.9, R_b=0.25, theta_0=0.4, r=0.04),
    dict(drive="tracked", shape="lemniscate", size=1.6, B=0.6, chi=1.4, x_v=0.05, r=0.09),
)


DEFINITION = Definition(
    name="Trajectory",
    description="Reference trajectory (line, circle, lemniscate) with the input references of a chosen "
                "drive (docs/models.md §5); <u>_ref feeds input <u> of that drive's FMU",
    variables=[
        enum_parameter("shape", ("line", "circle", "lemniscate"), "circle", "PathShape", "path shape"),
        parameter("size", 1.0, "m", "circle radius (signed; < 0 turns right) or lemniscate half-width"),
        parameter("speed", 0.5, "m/s", "path speed (mean speed for the lemniscate)", gt=0.0),
        parameter("x0", 0.0, "m", "start position x"),
        parameter("y0", 0.0, "m", "start position y"),
        parameter("phi0", 0.0, "rad", "start heading"),
        enum_parameter("drive", DRIVES, "diffdrive", "TrajectoryDrive",
                       "drive whose input references are given; holonomic drives keep the heading along the path"),
        parameter("r", 0.05, "m", "wheel radius (diffdrive, tricycle rear wheels, ackermann, mecanum, omni3; "
                                  "tracked: sprocket radius)", gt=0.0),
        parameter("L", 0.3, "m", "wheel separation (diffdrive)", gt=0.0),
        parameter("d", 1.0, "m", "distance from the rear axle to the steered wheel (bicycle_*, tricycle); "
                                 "wheelbase (ackermann)", gt=0.0),
        parameter("l", 0.5, "m", "rear track (tricycle); track (ackermann)", gt=0.0),
        enum_parameter("tricycle_drive", ("front", "rear"), "front", "TricycleDrive",
                       "the Tricycle FMU's drive (tricycle): front: v_s is the steered wheel's ground speed; "
                       "rear: v_s is the rear-axle-midpoint speed"),
        parameter("alpha_max", 1.4, "rad", "steering saturation, in (0, pi/2) (bicycle_rear, tricycle rear drive, "
                                           "ackermann; bicycle_steer_rate: its limit, not applied to alpha_ref)",
                  gt=0.0, lt=1.5707963267948966),
        parameter("l_x", 0.2, "m", "half wheelbase (mecanum)", gt=0.0),
        parameter("l_y", 0.15, "m", "half track (mecanum)", gt=0.0),
        parameter("R_b", 0.2, "m", "distance from the centre to each wheel (omni3)", gt=0.0),
        parameter("theta_0", 0.0, "rad", "angular position of wheel 1 from body x (omni3)"),
        parameter("B", 0.5, "m", "track separation (tracked)", gt=0.0),
        parameter("chi", 1.0, "1", "terrain factor >= 1: track ICRs at ±chi B/2 (tracked)", ge=1.0),
        parameter("x_v", 0.0, "m", "longitudinal position of the vehicle ICR (tracked; the path is followed "
                                   "by the reference point only for x_v = 0)"),
        output("x_ref", "m", "reference position x"),
        output("y_ref", "m", "reference position y"),
        output("phi_ref", "rad", "reference heading (continuous)"),
        output("v_ref", "m/s", "reference forward speed; input v of unicycle, bicycle_steer_rate, ackermann"),
        output("omega_ref", "rad/s", "reference yaw rate; input omega of unicycle"),
        output("kappa_ref", "1/m", "reference curvature"),
        *[output(n, unit, desc + _uses(*drives) + "; 0.0 for the other drives")
          for n, unit, desc, drives in DRIVE_OUT],
    ],
    adapter=Adapter,
    script=lambda t: {},
    cases=(
        dict(shape="line", speed=1.3, phi0=0.6, x0=2.0),
        dict(shape="lemniscate", size=2.0),
        dict(shape="circle", size=-1.5, speed=0.8, y0=1.0, phi0=-1.0),
        dict(shape="lemniscate", size=0.7, speed=1.1, phi0=2.0, r=0.1, L=0.6),
        *DRIVE_CASES,
    ),
)
