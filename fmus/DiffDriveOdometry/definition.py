"""DiffDriveOdometry: dead reckoning from two wrapping wheel encoders (MODELS.md §4)."""

import math

import numpy as np

from wmr_fmu.fmi.definition import Adapter as _Adapter
from wmr_fmu.fmi.definition import (Definition, int_input, int_parameter, integrator_parameter, output, parameter,
                                    pose_outputs, pose_parameters)
from wmr_fmu.models.odometry import DiffDriveOdometry

_ARRAYS = {"_last": np.int64, "pose": float, "P": float, "total_counts": np.int64, "path_length": float,
           "v": float, "v_y": float, "omega": float}


class Adapter(_Adapter):
    def build(self, p):
        self.model = DiffDriveOdometry(r=p["r"], L=p["L"], cpr=p["cpr"], bits=p["bits"], method=p["integrator"],
                                       k=p["k"])
        self.pose0 = [p["x0"], p["y0"], p["phi0"]]
        return {"est": None, "t_last": None}

    def _load(self):
        for k, dt in _ARRAYS.items():
            v = self.state["est"][k]
            setattr(self.model, k, None if v is None else np.array(v, dtype=dt))

    def _save(self):
        self.state["est"] = {k: None if getattr(self.model, k) is None else np.asarray(getattr(self.model, k)).tolist()
                             for k in _ARRAYS}

    def advance(self, t, h, u):
        counts = np.array([u["count_L"], u["count_R"]])
        if self.state["est"] is None:
            self.model.reset(counts, pose=np.array(self.pose0))
        else:
            self._load()
            self.model.update(counts, dt=t - self.state["t_last"])
        self.state["t_last"] = t
        self._save()

    def compute_outputs(self, u):
        est = self.state["est"]
        if est is None:
            pose, P, v, w = self.pose0, np.zeros((3, 3)), 0.0, 0.0
        else:
            pose, P = est["pose"], np.array(est["P"])
            v = 0.0 if est["v"] is None else est["v"]
            w = 0.0 if est["omega"] is None else est["omega"]
        return {"x": pose[0], "y": pose[1], "phi": pose[2], "v": v, "omega": w,
                "var_x": P[0][0], "var_y": P[1][1], "var_phi": P[2][2]}


def script(t):
    """A left turn read by 1024-count, 16-bit encoders; the right counter wraps near t = 3.6 s."""
    wrap = lambda n: ((n + 2 ** 15) % 2 ** 16) - 2 ** 15
    return {"count_L": wrap(math.floor(4000.0 * t)), "count_R": wrap(math.floor(9000.0 * t))}


DEFINITION = Definition(
    name="DiffDriveOdometry",
    description="Differential-drive odometry from wrapping wheel encoders, pose and its variances (MODELS.md §4)",
    variables=[
        parameter("r", 0.05, "m", "wheel radius", min=0.0),
        parameter("L", 0.3, "m", "wheel separation", min=0.0),
        int_parameter("cpr", 1024, "encoder counts per wheel revolution", min=1),
        int_parameter("bits", 16, "encoder counter width (2..32)", min=2, max=32),
        parameter("k", 1e-4, "m", "odometry error growth: variance per metre travelled", min=0.0),
        *pose_parameters(),
        integrator_parameter(),
        int_input("count_L", 0, "left encoder counter reading"),
        int_input("count_R", 0, "right encoder counter reading"),
        *pose_outputs(),
        output("v", "m/s", "forward speed over the last update"),
        output("omega", "rad/s", "yaw rate over the last update"),
        output("var_x", "m2", "variance of x"),
        output("var_y", "m2", "variance of y"),
        output("var_phi", "rad2", "variance of phi"),
    ],
    adapter=Adapter,
    script=script,
)
