"""DiffDrive: differential drive kinematics (docs/models.md §2, §3)."""

from wmr_fmu.fmi.adapters import PoseAdapter
from wmr_fmu.fmi.definition import (Definition, input_, integrator_parameter, output, parameter,
                                    pose_outputs, pose_parameters)
from wmr_fmu.models.diffdrive import DiffDrive

U = ("omega_L", "omega_R")


class Adapter(PoseAdapter):
    def make_model(self, p):
        return DiffDrive(r=p["r"], L=p["L"])

    def extra_outputs(self, u):
        v, omega = self.model.forward(u["omega_L"], u["omega_R"])
        return {"v": v, "omega": omega}


def script(t):
    """Straight, left arc, spin in place, right arc, reverse."""
    seg = [(0.0, 4.0, 4.0), (1.5, 2.0, 6.0), (3.0, -3.0, 3.0), (4.5, 7.0, 1.0), (6.0, -2.0, -2.5)]
    wl, wr = next((a, b) for t0, a, b in reversed(seg) if t >= t0 - 1e-12)
    return {"omega_L": wl, "omega_R": wr}


DEFINITION = Definition(
    name="DiffDrive",
    description="Differential drive kinematics: wheel speeds to pose (docs/models.md §2, §3)",
    variables=[
        parameter("r", 0.05, "m", "wheel radius", gt=0.0),
        parameter("L", 0.3, "m", "wheel separation (track)", gt=0.0),
        *pose_parameters(),
        integrator_parameter(),
        input_("omega_L", 0.0, "rad/s", "left wheel angular speed"),
        input_("omega_R", 0.0, "rad/s", "right wheel angular speed"),
        *pose_outputs(),
        output("v", "m/s", "forward speed of the axle midpoint, body frame", depends=U, init_depends=("r",) + U),
        output("omega", "rad/s", "yaw rate", depends=U, init_depends=("r", "L") + U),
    ],
    adapter=Adapter,
    script=script,
    stop_time=10.0,
    states=("x", "y", "phi"),
    cases=(dict(r=0.11, L=0.47, x0=1.5, y0=-2.0, phi0=2.9),),
)
