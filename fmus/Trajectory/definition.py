"""Trajectory: a reference path with its inverse kinematics for a differential drive (MODELS.md §5)."""

from wmr_fmu.fmi.definition import Adapter as _Adapter
from wmr_fmu.fmi.definition import Definition, enum_parameter, output, parameter
from wmr_fmu.models.diffdrive import DiffDrive
from wmr_fmu.models.paths import Trajectory

OUT = ("x_ref", "y_ref", "phi_ref", "v_ref", "omega_ref", "kappa_ref")


class Adapter(_Adapter):
    def build(self, p):
        drive = DiffDrive(r=p["r"], L=p["L"])
        size = None if p["shape"] == "line" else p["size"]
        self.model = Trajectory(p["shape"], size=size, speed=p["speed"], drive=drive,
                                pose0=(p["x0"], p["y0"], p["phi0"]))
        return {"t": 0.0}

    def advance(self, t, h, u):
        self.state["t"] = t + h

    def compute_outputs(self, u):
        ref = self.model.reference(self.state["t"])
        y = {k: float(ref[k]) for k in OUT}
        y["omega_L_ref"], y["omega_R_ref"] = float(ref["omega_L"]), float(ref["omega_R"])
        return y


DEFINITION = Definition(
    name="Trajectory",
    description="Reference trajectory (line, circle, lemniscate) with differential-drive wheel-speed references (MODELS.md §5)",
    variables=[
        enum_parameter("shape", ("line", "circle", "lemniscate"), "circle", "PathShape", "path shape"),
        parameter("size", 1.0, "m", "circle radius (signed; < 0 turns right) or lemniscate half-width"),
        parameter("speed", 0.5, "m/s", "path speed (mean speed for the lemniscate)"),
        parameter("x0", 0.0, "m", "start position x"),
        parameter("y0", 0.0, "m", "start position y"),
        parameter("phi0", 0.0, "rad", "start heading"),
        parameter("r", 0.05, "m", "wheel radius of the differential drive", min=0.0),
        parameter("L", 0.3, "m", "wheel separation of the differential drive", min=0.0),
        output("x_ref", "m", "reference position x"),
        output("y_ref", "m", "reference position y"),
        output("phi_ref", "rad", "reference heading (continuous)"),
        output("v_ref", "m/s", "reference forward speed"),
        output("omega_ref", "rad/s", "reference yaw rate"),
        output("kappa_ref", "1/m", "reference curvature"),
        output("omega_L_ref", "rad/s", "left wheel speed reference"),
        output("omega_R_ref", "rad/s", "right wheel speed reference"),
    ],
    adapter=Adapter,
    script=lambda t: {},
)
