"""Sweep figures carry the units of the modelDescription on every axis (issue: 'r' -> 'r [m]')."""

from __future__ import annotations

import pytest
from matplotlib.image import imread

from co_sim.batch import Metric, sweep
from co_sim.batch.store import axis_label
from co_sim.ssp import export_ssp
from co_sim.system import System


def test_metric_units_follow_their_signals():
    units = {"robot.x": "m", "robot.phi": "rad", "robot.count": "", "motor.i": "A"}
    assert Metric.parse("x=final(robot.x)").unit(units) == "m"
    assert Metric.parse("e=distance(robot.x,robot.y,1,0)").unit(units) == "m"
    assert Metric.parse("a=angle_error(robot.phi,0.5)").unit(units) == "rad"
    assert Metric.parse("q=integral(motor.i)").unit(units) == "A.s"
    assert Metric.parse("n=final(robot.count)").unit(units) == "1"
    assert Metric("f", lambda d, p: 0.0).unit(units) is None
    assert axis_label("robot.r", {"robot.r": "m"}) == "robot.r [m]"
    assert axis_label("robot.cpr", {"robot.cpr": ""}) == "robot.cpr [1]"
    assert axis_label("mine", {}) == "mine"


def test_a_sweep_writes_its_figures_with_units_in_the_labels(built_fmus, tmp_path, monkeypatch):
    s = System("ref")
    s.add_fmu("robot", built_fmus[("DiffDrive", 2)], parameters={"omega_L": 8.0, "omega_R": 12.0})
    ssp = export_ssp(s, tmp_path / "ref.ssp", step=0.05, stop=1.0)
    import matplotlib.axes
    labels = []
    for setter in ("set_xlabel", "set_ylabel"):
        orig = getattr(matplotlib.axes.Axes, setter)

        def spy(self, text, *a, _orig=orig, **kw):
            labels.append(text)
            return _orig(self, text, *a, **kw)
        monkeypatch.setattr(matplotlib.axes.Axes, setter, spy)
    res = sweep(ssp, grid={"robot.r": [0.04, 0.05, 0.06]}, metrics=["x=final(robot.x)"], out=tmp_path / "out",
                executor="serial", progress=False, plots=True)
    png = tmp_path / "out" / "plots" / "x.png"
    assert png in res.files and imread(png).shape[:2] == (400, 500)
    assert "robot.r [m]" in labels and "x [m]" in labels
