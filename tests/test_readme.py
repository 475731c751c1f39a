"""The README's quick starts run as written and give the closed-form results they promise."""

from __future__ import annotations

import math
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def python_blocks():
    return re.findall(r"```python\n(.*?)```", (ROOT / "README.md").read_text(), re.S)


def run_block(code, tmp_path, monkeypatch, capsys):
    from wmr_fmu import catalog
    monkeypatch.chdir(tmp_path)
    code = code.replace('"fmus/dist/', f'"{catalog.DIST_ROOT}/')
    exec(compile(code, "README.md", "exec"), {})
    return capsys.readouterr().out


def test_readme_has_three_python_quick_starts_and_at_most_150_lines():
    assert len(python_blocks()) == 3
    assert len((ROOT / "README.md").read_text().splitlines()) <= 150


def test_fmpy_quick_start_gives_the_closed_form_arc(built_fmus, tmp_path, monkeypatch, capsys):
    out = run_block(python_blocks()[0], tmp_path, monkeypatch, capsys)
    x, y, phi = map(float, out.split())
    r, L, wl, wr, t = 0.05, 0.3, 4.0, 6.0, 10.0
    v, w = r * (wl + wr) / 2, r * (wr - wl) / L
    assert (x, y, phi) == pytest.approx((v / w * math.sin(w * t), v / w * (1 - math.cos(w * t)), w * t), abs=1e-9)


def test_co_sim_quick_start_runs_and_writes_units(built_fmus, tmp_path, monkeypatch, capsys):
    run_block(python_blocks()[1], tmp_path, monkeypatch, capsys)
    header = (tmp_path / "out.csv").read_text().splitlines()[0]
    assert header.startswith("time [s],") and "robot.x [m]" in header


def test_can_quick_start_estimates_the_arc_of_the_counts(tmp_path, monkeypatch, capsys):
    out = run_block(python_blocks()[2], tmp_path, monkeypatch, capsys)
    pose = [float(v) for v in re.match(r"\[([^\]]*)\]", out).group(1).split()]
    # builtin diffdrive map: r = 0.05 m, L = 0.3 m, 4096 counts/rev; counts 40 k and 44 k, k = 0..99
    s_l, s_r = (0.05 * 2 * math.pi * 99 * c / 4096 for c in (40, 44))
    dphi, s = (s_r - s_l) / 0.3, (s_l + s_r) / 2
    assert pose == pytest.approx([s / dphi * math.sin(dphi), s / dphi * (1 - math.cos(dphi)), dphi], abs=1e-8)  # printed to 8 digits
    assert "'accepted': 100" in out and "'bad_checksum': 0" in out
