"""`wmr-fmu demo`: odometry errors of the reference system against encoder quantisation bounds."""

import numpy as np
import pytest

from co_sim.results import Result
from wmr_fmu.apps import demo


@pytest.fixture(scope="module")
def run(built_fmus, tmp_path_factory):
    out = tmp_path_factory.mktemp("demo")
    assert demo.main(["--out", str(out), "--stop", "10"]) == 0
    return out, Result.read_csv(out / "demo.csv")


def test_demo_writes_csv_with_units_and_png(run):
    out, data = run
    header = (out / "demo.csv").read_text().splitlines()[0].split(",")
    assert "robot.x [m]" in header and "odo_exact.phi [rad]" in header and "enc_L.count" in header
    assert data["time"][-1] == pytest.approx(10.0)
    assert (out / "demo.png").stat().st_size > 10_000


def test_demo_odometry_within_quantisation_bounds_and_ordered_by_integrator(run, built_fmus):
    _, data = run
    fmus = {n: built_fmus[(n, 2)] for n in demo.FMU_NAMES}
    sim = demo.reference_system(fmus).build("jacobi")
    res = _as_result(data)
    lag = demo.odometry_lag(sim, res)
    # independent bounds: a count floors each wheel angle, so every wheel's travel is short by
    # less than eps_s = 2 pi r/cpr, and the heading, (s_R - s_L)/L for every integrator, by
    # less than eps_s/L; an exact-arc position is then within eps_s + S eps_phi
    eps_s = 2 * np.pi * demo.ROBOT["r"] / demo.ENCODER["cpr"]
    eps_phi = eps_s / demo.ROBOT["b"]
    S = np.hypot(np.diff(data["robot.x"]), np.diff(data["robot.y"])).sum()
    e = demo.odometry_errors(res, lag)
    for m in demo.METHODS:
        assert e[m]["phi_max"] < eps_phi * (1 + 1e-6), m
    assert e["exact"]["pos_max"] < eps_s + S * eps_phi
    assert e["euler"]["pos_max"] >= e["rk2"]["pos_max"] >= e["exact"]["pos_max"]
    assert e["euler"]["pos_max"] > 5 * e["exact"]["pos_max"]  # first order vs exact arcs
    assert S > 3.0


def _as_result(data):
    names = [n for n in data.dtype.names if n != "time"]
    r = Result(np.asarray(data["time"]), names, [""] * len(names), ["Real"] * len(names),
               np.stack([np.asarray(data[n]) for n in names], -1))
    r.n_rows = len(data)
    return r


def test_demo_can_leg_estimate_equals_the_odometry_fmu(run):
    _, data = run
    res = _as_result(data)
    leg = demo.can_leg(res, period=0.0)
    n = len(np.arange(0, res.n_rows - demo.ODO_RATE, demo.ODO_RATE))
    assert leg["counters"]["accepted"] == n and leg["counters"]["bad_checksum"] == 0
    assert leg["max_diff_fmu"] <= 1e-12
    # the comparison can fail: one count off by a tick after the start moves the CAN estimate
    k = 5 * demo.ODO_RATE
    res.values[k:, res.names.index("enc_R.count")] += 1
    assert demo.can_leg(res, period=0.0)["max_diff_fmu"] > 1e-6
