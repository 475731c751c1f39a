"""DiffDriveGyroOdometry: wheel odometry fused with a yaw-rate gyro, an EKF over (x, y, phi, b_g)
(wmr_fmu.models.fusion.GyroOdometry over DiffDriveOdometry; docs/models.md §4, §11)."""

import math

import numpy as np

from wmr_fmu.fmi.adapters import _ODO_ARRAYS, _counts
from wmr_fmu.fmi.definition import (Adapter as _Adapter, Definition, counter_input, enum_parameter, input_,
                                    int_parameter, integrator_parameter, output, parameter, pose_outputs,
                                    pose_parameters)
from wmr_fmu.models import _checks
from wmr_fmu.models.fusion import MODES, GyroOdometry
from wmr_fmu.models.odometry import DiffDriveOdometry

COUNTS = ("count_L", "count_R")


class Adapter(_Adapter):
    """Counts set at t_k are the readings at t_k (doStep(t_0) latches them); the gyro rate set at
    t_(k-1) is held over the update interval (t_(k-1), t_k], like an odometry FMU's aux signal."""

    def build(self, p):
        odo = DiffDriveOdometry(r=p["r"], L=p["L"], cpr=p["cpr"], bits=p["bits"], method=p["integrator"], k=p["k"])
        psd = {n: _checks.nonnegative(n, p[n]) for n in ("noise_psd", "bias_walk_psd")}
        self.model = GyroOdometry(odo, noise_density=math.sqrt(psd["noise_psd"]),
                                  bias_walk=math.sqrt(psd["bias_walk_psd"]), bias0=p["bias0"],
                                  bias_sigma0=p["bias_sigma0"], mode=p["mode"])
        self.pose0 = [p["x0"], p["y0"], p["phi0"]]
        return {"est": None, "t_last": None, "gyro": None}

    def _load(self):
        est, odo = self.state["est"], self.model.odo
        for k, dt in _ODO_ARRAYS.items():
            v = est["odo"][k]
            setattr(odo, k, None if v is None else np.array(v, dtype=dt))
        self.model.pose = np.array(est["pose"], dtype=float)
        self.model.P = np.array(est["P"], dtype=float)
        self.model.bias = float(est["bias"])

    def _save(self):
        odo, m = self.model.odo, self.model
        self.state["est"] = {
            "odo": {k: None if getattr(odo, k) is None else np.asarray(getattr(odo, k)).tolist() for k in _ODO_ARRAYS},
            "pose": [float(v) for v in m.pose], "P": np.asarray(m.P, dtype=float).tolist(), "bias": float(m.bias)}

    def advance(self, t, h, inputs):
        counts = _counts(inputs, COUNTS)
        if self.state["est"] is None:
            self.model.reset(counts, pose=np.array(self.pose0, dtype=float))
        else:
            self._load()
            self.model.update(counts, gyro_rate=self.state["gyro"], dt=t - self.state["t_last"])
        self.state["t_last"] = t
        self.state["gyro"] = float(inputs["omega_g"])
        self._save()

    def compute_outputs(self, inputs):
        est = self.state["est"]
        if est is None:
            p = self.params
            pose, P, bias = self.pose0, np.diag([0.0, 0.0, 0.0, p["bias_sigma0"] ** 2]), p["bias0"]
        else:
            pose, P, bias = est["pose"], np.array(est["P"]), est["bias"]
        y = {"x": pose[0], "y": pose[1], "phi": pose[2], "bias": bias,
             "var_x": P[0][0], "var_y": P[1][1], "var_phi": P[2][2], "var_bias": P[3][3]}
        return {v.name: float(y[v.name]) for v in self.definition.outputs}


def wrap16(n):
    return ((n + 2 ** 15) % 2 ** 16) - 2 ** 15


TURN = 0.05 * 2 * math.pi * (9000 - 4000) / (1024 * 0.3)  # the wheels' yaw rate [rad/s] of the script


def script(t):
    """The left turn of DiffDriveOdometry's script (16-bit counters, the right one wraps near
    t = 3.6 s) read by a gyro with a bias of 0.02 rad/s and a slow scale wobble."""
    return {"count_L": wrap16(math.floor(4000.0 * t)), "count_R": wrap16(math.floor(9000.0 * t)),
            "omega_g": TURN * (1.0 + 0.01 * math.sin(3.0 * t)) + 0.02}


DEFINITION = Definition(
    name="DiffDriveGyroOdometry",
    description="Differential-drive odometry fused with a yaw-rate gyro: EKF over pose and gyro bias "
                "(wheel slip model, gyro white noise and bias random walk; docs/models.md §4, §11)",
    variables=[
        parameter("r", 0.05, "m", "wheel radius", gt=0.0),
        parameter("L", 0.3, "m", "wheel separation", gt=0.0),
        int_parameter("cpr", 1024, "encoder counts per wheel revolution", gt=0),
        int_parameter("bits", 16, "encoder counter width (2..64)", min=2, max=64),
        parameter("k", 1e-4, "m", "wheel slip: variance per metre of wheel travel", ge=0.0),
        parameter("noise_psd", 1e-6, "rad2/s", "gyro white-noise power spectral density (noise density "
                  "squared; heading variance noise_psd dt per step)", ge=0.0),
        parameter("bias_walk_psd", 1e-8, "rad2/s3", "gyro bias random-walk PSD (bias variance "
                  "bias_walk_psd dt per step)", ge=0.0),
        parameter("bias0", 0.0, "rad/s", "initial gyro bias estimate"),
        parameter("bias_sigma0", 0.01, "rad/s", "standard deviation of the initial bias estimate", ge=0.0),
        enum_parameter("mode", MODES, "fused", "GyroMode",
                       "fused: the wheels' heading change corrects the bias (EKF); gyro: heading from the "
                       "gyro alone, integral of (omega_g - bias), bias held"),
        *pose_parameters(),
        integrator_parameter(),
        counter_input("count_L", "left encoder counter reading"),
        counter_input("count_R", "right encoder counter reading"),
        input_("omega_g", 0.0, "rad/s", "gyro yaw rate (counter-clockwise positive), held over the update "
               "interval after it is set"),
        *pose_outputs(),
        output("bias", "rad/s", "gyro bias estimate", init_depends=("bias0",)),
        output("var_x", "m2", "variance of x"),
        output("var_y", "m2", "variance of y"),
        output("var_phi", "rad2", "variance of phi"),
        output("var_bias", "rad2/s2", "variance of the bias estimate"),
    ],
    adapter=Adapter,
    script=script,
    cases=(
        dict(mode="gyro"),
        dict(integrator="euler", bits=12, k=0.0, bias0=0.01),
        dict(integrator="rk2", r=0.08, L=0.5, cpr=333, x0=1.0, phi0=-2.0, noise_psd=1e-4, bias_walk_psd=1e-5),
        dict(bias_sigma0=0.0, bias_walk_psd=0.0),
    ),
)
