"""co_sim on the catalog FMUs: a two-FMU closed form, and the reference system against libcosim and fmpy."""

import math

import numpy as np
import pytest

from co_sim.reference import run_fmpy_ssp, run_libcosim
from co_sim.ssp import export_ssp
from co_sim.system import System
from wmr_fmu.apps import demo

STEP, STOP = 5e-3, 0.25


@pytest.fixture(scope="module")
def fmus(built_fmus):
    return {n: built_fmus[(n, 2)] for n in demo.FMU_NAMES + ("DiffDrive",)}


@pytest.mark.parametrize("fmi", [2, 3])
@pytest.mark.parametrize("algorithm", ["jacobi", "gauss-seidel"])
def test_trajectory_into_diffdrive_is_the_closed_form_circle(built_fmus, algorithm, fmi):
    # constant wheel speeds of a circle: the exact integrator follows docs/models.md §3 for any step
    R, speed, r, L = 1.5, 0.4, 0.05, 0.3
    s = System("circle")
    s.add_fmu("traj", built_fmus[("Trajectory", fmi)], parameters=dict(shape="circle", size=R, speed=speed,
                                                                       r=r, L=L))
    s.add_fmu("robot", built_fmus[("DiffDrive", fmi)], parameters={"r": r, "L": L, "integrator": "exact"})
    for side in "LR":
        s.connect(f"traj.omega_{side}_ref", f"robot.omega_{side}")
    res = s.run(stop=2.0, step=0.1, algorithm=algorithm)
    w = speed / R
    # the references are constant from t = 0 and reach the robot by the initial exchange, so
    # Jacobi's one-step delay does not show: both algorithms give the closed-form circle
    t = res["time"]
    np.testing.assert_allclose(res["robot.x"], R * np.sin(w * t), atol=1e-12)
    np.testing.assert_allclose(res["robot.y"], R * (1 - np.cos(w * t)), atol=1e-12)
    np.testing.assert_allclose(res["robot.phi"], w * t, atol=1e-12)


def test_reference_system_in_libcosim_matches_co_sim_jacobi(fmus, tmp_path):
    system = demo.reference_system(fmus)
    ours = system.run(stop=STOP, step=STEP, algorithm="jacobi")
    ssp = export_ssp(system, tmp_path / "reference.ssp", step=STEP, stop=STOP)
    # libcosim ignores FMI 2 Enumeration variables (it logs so), so it cannot set the odometry
    # integrator: only odo_exact, which uses the default, is comparable among the estimators
    skip = ("odo_euler.", "odo_rk2.")
    signals = [n for n in ours.names if not n.startswith(skip)]
    t, lc, _ = run_libcosim(ssp, STOP, STEP, signals)
    for sig in signals:
        rows = np.rint(t[sig] / STEP).astype(int)
        assert len(rows) >= STOP / STEP / demo.ODO_RATE - 1
        np.testing.assert_allclose(lc[sig], ours[sig][rows], rtol=0, atol=1e-9, err_msg=sig)
    assert np.ptp(ours["robot.x"]) > 0.05  # the robot moved


def test_reference_system_in_fmpy_matches_co_sim_with_zero_started_connections(fmus, tmp_path):
    # simulate_ssp steps every FMU at the base step and starts every connection at 0
    system = demo.reference_system(fmus, odo_rate=1)
    ours = system.run(stop=STOP, step=STEP, algorithm="jacobi", init_exchange=False)
    ssp = export_ssp(system, tmp_path / "reference1.ssp", step=STEP, stop=STOP)
    signals = [n for n in ours.names if n.split(".")[1] in ("x", "y", "phi", "u", "tau", "count")]
    t, fp, _ = run_fmpy_ssp(ssp, STOP, STEP, signals)
    np.testing.assert_allclose(t, ours["time"][1:], atol=1e-12)
    for sig in signals:
        np.testing.assert_allclose(fp[sig], ours[sig][1:], rtol=0, atol=1e-9, err_msg=sig)


def test_shipped_reference_ssp_is_the_demo_system_and_runs_with_the_cli(fmus, tmp_path):
    from pathlib import Path

    from wmr_fmu.apps.cosim import main
    from co_sim.results import Result
    from co_sim.ssp import import_ssp
    shipped = Path(__file__).resolve().parents[2] / "examples" / "reference_system.ssp"
    ssp = import_ssp(shipped)
    try:
        ref = demo.reference_system(fmus)
        assert sorted(ssp.system.connections) == sorted(ref.connections)
        assert {n: (i.rate, i.parameters) for n, i in ssp.system.instances.items()} == {
            n: (i.rate, {k: ssp.system.instances[n].component._enum_value(k, v) if isinstance(v, str) else v
                         for k, v in i.parameters.items()}) for n, i in ref.instances.items()}
        assert (ssp.step, ssp.stop) == (demo.STEP, 20.0)
        ours = ssp.system.run(stop=0.1, step=demo.STEP)  # the shipped FMUs through the API
    finally:
        ssp.close()
    out = tmp_path / "r.csv"
    assert main(["run", str(shipped), "--stop", "0.1", "--out", str(out)]) == 0
    back = Result.read_csv(out)
    for sig in ("robot.x", "robot.y", "odo_exact.x", "enc_L.count"):
        np.testing.assert_array_equal(back[sig], ours[sig])
    assert math.isclose(back["time"][-1], 0.1) and np.ptp(back["robot.x"]) > 0

