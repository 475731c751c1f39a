"""Every FMI 2 FMU in libcosim (libcosimpy: a C++ master on the FMI Library) gives the
same result as the Python model on the scripted inputs (fixed step, as libcosim steps)."""

from __future__ import annotations

import numpy as np
import pytest

from wmr_fmu import catalog
from wmr_fmu.fmi.reference import fmi_value

libcosim = pytest.importorskip("libcosimpy.CosimExecution")
from libcosimpy.CosimEnums import CosimVariableType  # noqa: E402
from libcosimpy.CosimLogging import CosimLogLevel, log_output_level  # noqa: E402
from libcosimpy.CosimExecution import CosimExecution  # noqa: E402
from libcosimpy.CosimManipulator import CosimManipulator  # noqa: E402
from libcosimpy.CosimObserver import CosimObserver  # noqa: E402
from libcosimpy.CosimSlave import CosimLocalSlave  # noqa: E402

NAMES = list(catalog.definition_files())
H = 0.05  # exactly 50 000 000 ns
log_output_level(CosimLogLevel.WARNING)
N = 40


def run_in_libcosim(path, defn, params):
    ex = CosimExecution.from_step_size(int(round(H * 1e9)))
    idx = ex.add_local_slave(CosimLocalSlave(fmu_path=str(path), instance_name="robot"))
    vrs = {v.name.decode(): (v.reference, CosimVariableType(v.type)) for v in ex.slave_variables(idx)}
    over = CosimManipulator.create_override()
    ex.add_manipulator(over)
    obs = CosimObserver.create_last_value()
    ex.add_observer(obs)
    for name, value in params.items():
        vr, vt = vrs[name]
        (ex.real_initial_value if vt == CosimVariableType.REAL else ex.integer_initial_value)(idx, vr, value)
    sched = defn.schedule(steps=(H,), n_steps=N)

    def is_real(name):
        return vrs[name][1] == CosimVariableType.REAL

    for name, value in sched[0][2].items():
        (ex.real_initial_value if is_real(name) else ex.integer_initial_value)(idx, vrs[name][0], value)
    outs = [v for v in defn.outputs]
    rows = []
    for t, h, u in sched:
        reals = [n for n in u if is_real(n)]
        ints = [n for n in u if not is_real(n)]
        if reals:
            over.slave_real_values(idx, [vrs[n][0] for n in reals], [u[n] for n in reals])
        if ints:
            over.slave_integer_values(idx, [vrs[n][0] for n in ints], [u[n] for n in ints])
        assert ex.step(1)
        row = []
        for v in outs:
            vr, vt = vrs[v.name]
            get = obs.last_real_values if vt == CosimVariableType.REAL else obs.last_integer_values
            row.append(get(idx, [vr])[0])
        rows.append(row)
    return np.array(rows, dtype=float), sched


@pytest.mark.parametrize("name", NAMES)
def test_fmi2_fmu_in_libcosim_matches_python_model(built_fmus, name):
    d = catalog.get(name)
    # non-default parameters, so the values libcosim sets are seen by the FMU
    # (libcosim does not expose Enumeration variables: those keep their start value)
    params = {p.name: (min(p.start * 1.1, 0.95 * p.max if p.max is not None else float("inf"))
                       if p.type == "Real" and p.start else p.to_raw(p.start))
              for p in d.parameters if p.type != "Enumeration"}
    params.update({n: 0.3 for n in ("x0", "y0") if n in params})
    got, sched = run_in_libcosim(built_fmus[name, 2], d, params)
    raw_to_value = {p.name: p.to_value(params[p.name]) for p in d.parameters if p.name in params}
    p = {**d.defaults(), **raw_to_value}
    ref = np.array([[fmi_value(2, v, x, p) for v, x in zip(d.outputs, r[1 + len(d.inputs):])]
                    for r in d.run(raw_to_value, schedule=sched)], dtype=float)[1:]
    np.testing.assert_allclose(got, ref, rtol=0, atol=1e-12)


_NAN_STEP = r'''
import math, sys
from libcosimpy.CosimExecution import CosimExecution
from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
from libcosimpy.CosimManipulator import CosimManipulator
from libcosimpy.CosimObserver import CosimObserver
from libcosimpy.CosimSlave import CosimLocalSlave
log_output_level(CosimLogLevel.WARNING)
ex = CosimExecution.from_step_size(50_000_000)
idx = ex.add_local_slave(CosimLocalSlave(fmu_path=sys.argv[1], instance_name="robot"))
vr = {v.name.decode(): v.reference for v in ex.slave_variables(idx)}
over = CosimManipulator.create_override()
ex.add_manipulator(over)
obs = CosimObserver.create_last_value()
ex.add_observer(obs)
ex.real_initial_value(idx, vr["omega_L"], 1.0)
print(ex.step(1), obs.last_real_values(idx, [vr["x"]])[0], flush=True)
over.slave_real_values(idx, [vr["omega_R"]], [math.nan])
print(ex.step(1), obs.last_real_values(idx, [vr["x"]])[0], flush=True)
'''


def test_libcosim_reports_a_refused_input_as_an_error_and_carries_on(built_fmus):
    """A NaN input at a step: libcosim logs the model's status error and message, step() is False,
    the outputs keep their values. (A failed exitInitializationMode, Error or Fatal, native C FMU
    or Python, makes libcosim 0.0.x throw from a worker thread and abort: not tested here.)"""
    import subprocess
    import sys
    p = subprocess.run([sys.executable, "-c", _NAN_STEP, str(built_fmus["DiffDrive", 2])],
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr[-2000:]
    out = [line.split() for line in p.stdout.splitlines() if line.startswith(("True", "False"))]
    (ok1, x1), (ok2, x2) = out
    assert (ok1, ok2) == ("True", "False") and x2 == x1
    # docs/models.md §3, exact integrator, defaults r = 0.05 m, L = 0.3 m, wL = 1, wR = 0 rad/s:
    # v = r (wL + wR) / 2, omega = r (wR - wL) / L, x = v sin(omega h) / omega
    v, omega, h = 0.05 / 2, -0.05 / 0.3, 0.05
    assert float(x1) == pytest.approx(v * np.sin(omega * h) / omega, abs=1e-15)
    log = p.stdout + p.stderr   # libcosim logs to stdout
    assert "[FMI status=error, category=logStatusError] DiffDrive: input omega_R is not finite (nan) at t=0.05" in log
    assert "status=fatal" not in log and "Fatal py exception" not in log
