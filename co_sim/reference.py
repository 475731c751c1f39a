"""Other masters run on the same SSP, for comparison: libcosim (libcosimpy) and fmpy.ssp.

Both return ``(time, {"instance.variable": array}, wall_time)`` with one row per
communication point after the start (libcosim's observer samples, fmpy's rows shifted to
the step end). libcosim samples an instance only when it steps, so its ``time`` is a dict
of per-signal sample times.
"""

from __future__ import annotations

import time as _time
from pathlib import Path


def run_libcosim(ssp: str | Path, stop: float, step: float, signals, start: float = 0.0):
    """Run the SSP in libcosim with its fixed-step (Jacobi) algorithm; wall time in ``.wall``."""
    from libcosimpy.CosimEnums import CosimVariableType
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimObserver import CosimObserver
    import numpy as np

    ns = int(round(step * 1e9))
    ex = CosimExecution.from_ssp_file(str(ssp), ns)
    index = {s.name.decode(): s.index for s in ex.slave_infos()}
    n = int(round((stop - start) / step))
    obs = CosimObserver.create_time_series(buffer_size=n + 2)
    ex.add_observer(obs)
    wanted = []
    for sig in signals:
        inst, var = sig.split(".", 1)
        if inst not in index:
            raise KeyError(f"libcosim has no instance {inst!r} (has {', '.join(index)})")
        vrs = {v.name.decode(): (v.reference, v.type) for v in ex.slave_variables(index[inst])}
        if var not in vrs:
            raise KeyError(f"libcosim: {inst} has no variable {var!r}")
        vr, t = vrs[var]
        vt = CosimVariableType(t)
        obs.start_time_series(index[inst], vr, vt)
        wanted.append((sig, index[inst], vr, vt))
    t0 = _time.perf_counter()
    ok = ex.simulate_until(int(round(stop * 1e9)))
    wall = _time.perf_counter() - t0
    if not ok:
        raise RuntimeError(f"libcosim failed to run {ssp}")
    out, time = {}, {}
    for sig, si, vr, vt in wanted:
        get = obs.time_series_real_samples if vt == CosimVariableType.REAL else obs.time_series_integer_samples
        tp, steps, vals = get(si, vr, from_step=1, sample_count=n)
        out[sig] = np.array(vals, dtype=float)
        time[sig] = np.array(tp, dtype=float) * 1e-9
    del obs, ex
    import gc
    gc.collect()
    return time, out, wall


def run_fmpy_ssp(ssp: str | Path, stop: float, step: float, signals, parameters=None, start: float = 0.0):
    """Run the SSP with fmpy.ssp.simulate_ssp (FMI 2 only, per-variable calls, connectors start at 0).

    simulate_ssp applies only the parameter set it is given, so the components' bindings
    (read by fmpy's own ``read_ssd``) are merged into one, names prefixed by the instance;
    parameters: extra {"instance.variable": value}.
    """
    import numpy as np
    from fmpy.ssp.simulation import simulate_ssp
    from fmpy.ssp.ssd import Parameter, ParameterSet, find_components, read_ssd

    merged = []
    for comp in find_components(read_ssd(str(ssp)).system):
        for b in comp.parameterBindings:
            for pset in b.parameterValues:
                merged += [Parameter(name=f"{comp.name}.{p.name}", type=p.type, value=p.value)
                           for p in pset.parameters]
    merged += [Parameter(name=k, value=v) for k, v in (parameters or {}).items()]
    ps = ParameterSet(parameters=merged) if merged else None
    t0 = _time.perf_counter()
    res = simulate_ssp(str(ssp), start_time=start, stop_time=stop - 0.5 * step, step_size=step,
                       parameter_set=ps)
    wall = _time.perf_counter() - t0
    # simulate_ssp stamps each row with the step's start time; the values are at its end
    time = res["time"] + step
    out = {}
    for sig in signals:
        field = sig
        if field not in res.dtype.names:
            cands = [f for f in res.dtype.names if f.endswith("." + sig)]
            if not cands:
                raise KeyError(f"fmpy.ssp result has no connector {sig!r}")
            field = cands[0]
        out[sig] = np.asarray(res[field], dtype=float)
    return time, out, wall
