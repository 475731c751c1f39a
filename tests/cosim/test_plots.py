"""What the figures of a run show, checked on their data (panels, signals, units, constants
folded into titles), and the PNG sizes the CLI writes (docs/cosim.md)."""

from __future__ import annotations

import numpy as np
import pytest
from matplotlib.image import imread

from co_sim import plots
from co_sim.results import Result
from co_sim.ssp import export_ssp
from fmus_for_tests import build_all
from wmr_fmu.apps.cosim import main as cli_main


def make_result():
    t = np.linspace(0.0, 2.0, 21)
    cols = {
        "robot.x": ("m", np.cos(t)), "robot.y": ("m", np.sin(t)), "robot.phi": ("rad", t),
        "robot.v": ("m/s", np.full_like(t, 0.5)), "robot.omega": ("rad/s", 1.0 + 1e-17 * t),
        "robot.theta_L": ("rad", 3 * t), "robot.count": ("", np.floor(10 * t)),
        "traj.omega_FL_ref": ("rad/s", np.zeros_like(t)), "traj.omega_FR_ref": ("rad/s", np.zeros_like(t)),
    }
    names = list(cols)
    r = Result(t, names, [cols[n][0] for n in names], ["Real"] * len(names),
               np.column_stack([cols[n][1] for n in names]))
    r.n_rows = len(t)
    return r


def test_panels_group_an_instance_by_unit_with_at_most_two_units_per_panel():
    r = make_result()
    panels = plots.signal_panels(r.names, r.units, r.__getitem__)
    got = [(p.instance, p.left_unit, p.left, p.right_unit, p.right) for p in panels]
    assert got == [("robot", "m", ["robot.x", "robot.y"], "rad", ["robot.phi", "robot.theta_L"]),
                   ("robot", "1", ["robot.count"], None, [])]


def test_constant_signals_are_folded_into_the_title_and_an_all_constant_instance_has_no_panel():
    r = make_result()
    panels = plots.signal_panels(r.names, r.units, r.__getitem__)
    assert panels[0].constants == {"robot.v": 0.5, "robot.omega": 1.0}  # 1e-17 t is rounding, not motion
    assert panels[0].title == "robot — constant: v=0.5, omega=1"
    assert panels[1].constants == {} and panels[1].title == "robot"
    assert "traj" not in {p.instance for p in panels}


def test_a_pattern_chooses_signals_and_draws_them_even_when_constant():
    r = make_result()
    panels = plots.signal_panels(r.names, r.units, r.__getitem__, "traj.*,robot.v")
    assert [(p.instance, p.left_unit, p.left) for p in panels] == [
        ("robot", "m/s", ["robot.v"]), ("traj", "rad/s", ["traj.omega_FL_ref", "traj.omega_FR_ref"])]
    with pytest.raises(ValueError, match="no recorded signal matches 'nosuch.*'"):
        plots.signal_panels(r.names, r.units, r.__getitem__, "nosuch.*")


def test_a_long_constant_list_is_cut_in_the_title():
    p = plots.Panel("traj", "m", ["traj.x"], constants={f"traj.c{k}": 0.0 for k in range(9)})
    assert p.title == "traj — constant: c0=0, c1=0, c2=0, c3=0, c4=0, c5=0 (+3 more)"


def test_figure_height_follows_the_panel_count(tmp_path):
    r = make_result()
    files = r.plot(tmp_path)
    img = imread(tmp_path / "signals.png")
    w, h = plots.figure_size(2)
    assert img.shape[:2] == (round(h * plots.DPI), round(w * plots.DPI)) == (490, 1000)
    assert [f.name for f in files] == ["trajectory.png", "signals.png"]
    assert imread(tmp_path / "trajectory.png").shape[:2] == (660, 660)


@pytest.fixture(scope="module")
def fmus(tmp_path_factory):
    return build_all(tmp_path_factory.mktemp("plot_fmus"))


def test_co_sim_run_plot_writes_the_documented_size_and_refuses_a_pattern_that_matches_nothing(fmus, tmp_path, capsys):
    from co_sim.system import System
    s = System("chain")
    s.add_fmu("src", fmus["Integrator"], parameters={"x0": 1.0, "u": 0.5})
    s.add_fmu("g", fmus["Gain"], parameters={"k": 3.0, "b": -1.0})
    s.connect("src.y", "g.u")
    ssp = export_ssp(s, tmp_path / "c.ssp", step=0.1, stop=1.0)
    out = tmp_path / "r" / "res.csv"
    assert cli_main(["run", str(ssp), "--out", str(out), "--plot"]) == 0
    img = imread(tmp_path / "r" / "res_signals.png")
    assert img.shape[:2] == (490, 1000)  # two instances (src, g): two panels of 200 px + 90 px
    assert cli_main(["run", str(ssp), "--out", str(out), "--plot", "--signals", "zz.*"]) == 2
    assert "no recorded signal matches 'zz.*'" in capsys.readouterr().err
