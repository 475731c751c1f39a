"""The Trajectory FMU's drive references (issue 4): for every drive its outputs equal
``paths.Trajectory(..., drive=<model>)``, the ports it does not set are 0.0, and the
references of a circle, fed open loop into the drive's own FMU, make it drive the circle
x = R sin(v t/R), y = R (1 - cos(v t/R)) (closed form, not the Python model)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from fmpy.fmi1 import FMICallException

from wmr_fmu import catalog
from wmr_fmu.fmi.host import Instance
from wmr_fmu.models import Ackermann, BicycleFront, BicycleRear, BicycleSteerRate, DiffDrive, Mecanum, Omni
from wmr_fmu.models import Tracked, Tricycle, Unicycle
from wmr_fmu.models.paths import Trajectory

DEFN = catalog.get("Trajectory")
DRIVE_OUT = [o.name for o in DEFN.outputs][6:]
PATH_OUT = ("x_ref", "y_ref", "phi_ref", "v_ref", "omega_ref", "kappa_ref")

# drive item: (FMU parameters, the Python model, {output: reference key of paths.Trajectory})
WHEELS4 = {f"omega_{k}_ref": f"omega_{k}" for k in ("FL", "FR", "RL", "RR")}
CASES = {
    "diffdrive": (dict(r=0.07, L=0.42), DiffDrive(0.07, 0.42), {"omega_L_ref": "omega_L", "omega_R_ref": "omega_R"}),
    "unicycle": ({}, Unicycle(), {}),
    "bicycle_front": (dict(d=0.45), BicycleFront(0.45), {"v_s_ref": "v_s", "alpha_ref": "alpha"}),
    "bicycle_rear": (dict(d=0.8, alpha_max=0.5), BicycleRear(0.8, 0.5), {"v_r_ref": "v_r", "alpha_ref": "alpha"}),
    "bicycle_steer_rate": (dict(d=0.7), BicycleSteerRate(0.7), {"gamma_ref": "gamma", "alpha_ref": "alpha_ref"}),
    "tricycle": (dict(d=0.6, l=0.4, r=0.12, tricycle_drive="rear", alpha_max=0.9),
                 Tricycle(0.6, 0.4, 0.12, drive="rear", alpha_max=0.9),
                 {"v_s_ref": "v_s", "alpha_ref": "alpha", "omega_RL_ref": "omega_RL", "omega_RR_ref": "omega_RR"}),
    "ackermann": (dict(d=2.5, l=1.5, r=0.3, alpha_max=0.6), Ackermann(2.5, 1.5, 0.3, 0.6),
                  {"alpha_ref": "alpha", **WHEELS4}),
    "mecanum": (dict(r=0.06, l_x=0.25, l_y=0.18), Mecanum(0.06, 0.25, 0.18), WHEELS4),
    "omni3": (dict(r=0.04, R_b=0.25, theta_0=0.4), Omni(0.04, 0.25, 0.4, n=3),
              {f"omega_{i}_ref": ("omega", i - 1) for i in (1, 2, 3)}),
    "tracked": (dict(r=0.09, B=0.6, chi=1.4, x_v=0.05), Tracked(0.09, 0.6, 1.4, 0.05),
                {"omega_L_ref": "omega_L", "omega_R_ref": "omega_R"}),
}
PATH = dict(shape="lemniscate", size=1.3, speed=0.9, x0=0.4, y0=-0.2, phi0=0.7)
STEPS = [0.1] * 12 + [0.37, 1.1, 2.9]


def _expected(ref, ports, name):
    key = ports.get(name)
    if key is None:
        return 0.0
    if isinstance(key, tuple):
        return float(ref[key[0]][key[1]])
    return float(ref[key])


def test_every_drive_of_the_catalog_is_an_item():
    assert DEFN.by_name["drive"].items == tuple(CASES)
    assert DEFN.by_name["drive"].start == "diffdrive"


@pytest.mark.parametrize("fmi", (2, 3))
@pytest.mark.parametrize("drive", list(CASES))
def test_references_are_the_python_trajectorys(built_fmus, drive, fmi):
    params, model, ports = CASES[drive]
    path = Trajectory("lemniscate", size=PATH["size"], speed=PATH["speed"], drive=model,
                      pose0=(PATH["x0"], PATH["y0"], PATH["phi0"]))
    assert set(ports) <= set(DRIVE_OUT)
    i = Instance(built_fmus["Trajectory", fmi])
    try:
        i.initialize({**PATH, **params, "drive": drive})
        t, nonzero = 0.0, set()
        for h in [0.0] + STEPS:
            if h:
                i.step(t, h)
                t += h
            ref = path.reference(t)
            got = dict(zip(PATH_OUT + tuple(DRIVE_OUT), i.get(*PATH_OUT, *DRIVE_OUT)))
            want = {**{k: float(ref[k]) for k in PATH_OUT}, **{n: _expected(ref, ports, n) for n in DRIVE_OUT}}
            for n in got:
                assert got[n] == pytest.approx(want[n], rel=1e-12, abs=1e-12), (n, t)
            nonzero |= {n for n in ports if got[n] != 0.0}
        assert nonzero == set(ports)  # every port of the drive is exercised
    finally:
        i.close()


# drive item: (drive FMU, its parameters, position tolerance [m]); circle R = 6 m at 1.2 m/s.
# Constant references and the exact SE(2) integrator: rounding only (measured <= 2e-14 m)
R, V = 6.0, 1.2
LOOP = {
    "diffdrive": ("DiffDrive", dict(r=0.07, L=0.42), 1e-12),
    "unicycle": ("Unicycle", {}, 1e-12),
    "bicycle_front": ("BicycleFront", dict(d=0.45), 1e-12),
    "bicycle_rear": ("BicycleRear", dict(d=0.8, alpha_max=0.5), 1e-12),
    # RK4 sub-steps of x' = v cos(phi): global error ~ (omega h/n_sub)^4 (6.5e-8 m with n_sub = 8)
    "bicycle_steer_rate": ("BicycleSteerRate", dict(d=0.7, n_sub=32), 1e-9),
    "tricycle": ("Tricycle", dict(d=0.6, l=0.4, r=0.12, alpha_max=0.9), 1e-12),
    "ackermann": ("Ackermann", dict(d=2.5, l=1.5, r=0.3, alpha_max=0.6), 1e-12),
    "mecanum": ("Mecanum", dict(r=0.06, l_x=0.25, l_y=0.18), 1e-12),
    "omni3": ("Omni3", dict(r=0.04, R_b=0.25, theta_0=0.4), 1e-12),
    "tracked": ("Tracked", dict(r=0.09, B=0.6, chi=1.4), 1e-12),
}


@pytest.mark.parametrize("fmi", (2, 3))
@pytest.mark.parametrize("drive", list(LOOP))
def test_the_drive_fed_with_the_references_follows_the_circle(built_fmus, drive, fmi):
    fmu, params, tol = LOOP[drive]
    dfn = catalog.get(fmu)
    wired = [n for n in DRIVE_OUT + ["v_ref", "omega_ref"] if n[:-4] in dfn.by_name
             and dfn.by_name[n[:-4]].causality == "input"]
    assert {n[:-4] for n in wired} == {u.name for u in dfn.inputs}
    traj, robot = Instance(built_fmus["Trajectory", fmi]), Instance(built_fmus[fmu, fmi])
    try:
        traj.initialize({"shape": "circle", "size": R, "speed": V, "drive": drive,
                         **{k: v for k, v in params.items() if k in DEFN.by_name}})
        start = dict(zip(wired, traj.get(*wired)))
        extra = {"alpha0": traj.get("alpha_ref")[0]} if drive == "bicycle_steer_rate" else {}
        if "integrator" in dfn.by_name and "exact" in dfn.by_name["integrator"].items:
            extra["integrator"] = "exact"
        robot.initialize({**params, **extra}, {n[:-4]: u for n, u in start.items()})
        t, worst = 0.0, 0.0
        for h in [0.25] * 20 + [1.7, 3.3]:
            robot.set(**{n[:-4]: u for n, u in zip(wired, traj.get(*wired))})
            robot.step(t, h)
            traj.step(t, h)
            t += h
            x, y, phi = robot.get("x", "y", "phi")
            w = V * t / R
            worst = max(worst, math.hypot(x - R * math.sin(w), y - R * (1 - math.cos(w))))
            assert phi == pytest.approx(w, abs=tol), t
        assert worst <= tol
        assert t > 2 * math.pi * R / V / 4  # a quarter lap at least
    finally:
        traj.close()
        robot.close()


@pytest.mark.parametrize("fmi", (2, 3))
@pytest.mark.parametrize("params,message", [
    (dict(drive="bicycle_steer_rate", speed=0.0), "speed must be > 0, got 0.0"),
    (dict(drive=11), "drive must be one of 1=diffdrive, 2=unicycle, 3=bicycle_front, 4=bicycle_rear, "
                     "5=bicycle_steer_rate, 6=tricycle, 7=ackermann, 8=mecanum, 9=omni3, 10=tracked, got 11"),
    (dict(drive="tracked", chi=0.5), "chi must be in [1.0, inf], got 0.5"),
    (dict(drive="ackermann", alpha_max=1.6), "alpha_max must be in (0.0, 1.5707963267948966), got 1.6"),
])
def test_a_bad_combination_is_refused_with_a_message(built_fmus, fmi, params, message):
    i = Instance(built_fmus["Trajectory", fmi])
    try:
        with pytest.raises(FMICallException, match="ExitInitializationMode"):
            i.initialize(params)
        assert (3, f"Trajectory: {message}") in i.messages, i.messages
    finally:
        i.close(terminate=False)
