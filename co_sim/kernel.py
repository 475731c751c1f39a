"""The compiled stepping kernel: a system of FMU instances stepped by C (``kernel.c``).

The master's plan (instances in the algorithm's order, rates, connections with their
factor/offset, recorded signals) becomes a list of operations, each one FMI call through
the function pointer of the loaded binary; ``kernel.c`` runs it for as many steps as the
record buffer holds per call. Results are bit-identical to the Python loop: the same calls
in the same order, the same conversions, no arithmetic but u = z * factor + offset.

Used by ``co_sim.system`` when every instance is an FMU and no algebraic loop is iterated
(Gauss-Seidel loops and Python components keep the Python loop), unless
``CO_SIM_KERNEL=0``. The library is compiled once per content with the system's C compiler
(``CC``, default ``cc``) into ``$XDG_CACHE_HOME/co_sim`` (default ``~/.cache/co_sim``);
without a compiler the Python loop runs and one warning says so.
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import shutil
import subprocess
import tempfile
import threading
import warnings
from ctypes import c_double, c_int32, c_int64, c_void_p
from pathlib import Path

import numpy as np

SOURCE = Path(__file__).with_name("kernel.c")
CFLAGS = ("-O2", "-std=c99", "-fPIC", "-shared", "-ffp-contract=off", "-D_POSIX_C_SOURCE=200112L")
OP_SET, OP_GET, OP_STEP2, OP_STEP3 = 0, 1, 2, 3
_TYPES = {np.dtype(np.float64): 0, np.dtype(np.float32): 1, np.dtype(np.int8): 2, np.dtype(np.uint8): 3,
          np.dtype(np.int16): 4, np.dtype(np.uint16): 5, np.dtype(np.int32): 6, np.dtype(np.uint32): 7,
          np.dtype(np.int64): 8, np.dtype(np.uint64): 9, np.dtype(np.bool_): 10}
TERMINATE = 100
EXCHANGE = 101  # a value not exact in the float64 exchange (co_sim.exchange)


class Op(ctypes.Structure):
    _fields_ = [("kind", c_int32), ("rate", c_int32), ("fmi3", c_int32), ("type", c_int32),
                ("fn", c_void_p), ("comp", c_void_p), ("vr", c_void_p), ("n", c_int64), ("buf", c_void_p),
                ("idx", c_void_p), ("factor", c_void_p), ("offset", c_void_p), ("h", c_double)]


class Run(ctypes.Structure):
    _fields_ = [("k", c_int64), ("n_steps", c_int64), ("every", c_int64), ("row", c_int64), ("rows", c_int64),
                ("failed_op", c_int64), ("status", c_int32), ("realtime", c_int32), ("t0", c_double),
                ("h", c_double), ("rt_factor", c_double), ("wall0", c_double), ("misses", c_int64),
                ("late_max", c_double), ("peak", c_double), ("lateness", c_void_p), ("tolerance", c_double),
                ("spin", c_double), ("wake", c_void_p), ("bad", c_int64)]


_lib = None
_tried = False


def cache_dir() -> Path:
    return Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "co_sim"


def library():
    """The loaded kernel library, compiled on first use; None (and one warning) without a compiler."""
    global _lib, _tried
    if _lib is not None or _tried:
        return _lib
    _tried = True
    cc = os.environ.get("CC", "cc")
    src = SOURCE.read_bytes()
    key = hashlib.sha256(src + repr((cc, CFLAGS)).encode()).hexdigest()[:20]
    so = cache_dir() / f"kernel-{key}.so"
    if not so.is_file():
        if shutil.which(cc) is None:
            warnings.warn(f"co_sim: no C compiler ({cc!r}) for the compiled stepping kernel; "
                          "systems step in the Python loop", RuntimeWarning, stacklevel=3)
            return None
        so.parent.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryDirectory(dir=so.parent) as d:
            tmp = Path(d) / so.name
            r = subprocess.run([cc, *CFLAGS, "-o", str(tmp), str(SOURCE), "-lm"], capture_output=True, text=True)
            if r.returncode != 0:
                warnings.warn(f"co_sim: compiling the stepping kernel failed ({r.stderr.strip()[:300]}); "
                              "systems step in the Python loop", RuntimeWarning, stacklevel=3)
                return None
            os.replace(tmp, so)
    lib = ctypes.CDLL(str(so))
    lib.wmr_kernel_run.restype = ctypes.c_int
    lib.wmr_kernel_run.argtypes = [c_void_p, c_int64, c_void_p, c_void_p, c_int64, c_void_p, c_int64,
                                   c_void_p, c_int64, ctypes.POINTER(Run)]
    lib.wmr_kernel_clock.restype = c_double
    _lib = lib
    return lib


_override: list = []


def enabled() -> bool:
    if _override:
        return _override[-1]
    return os.environ.get("CO_SIM_KERNEL", "1") != "0"


class enabled_as:
    """``with enabled_as(flag):`` the kernel on (True) or off (False) whatever CO_SIM_KERNEL says
    (a batch worker follows the sweep's process)."""

    def __init__(self, flag: bool):
        self.flag = bool(flag)

    def __enter__(self):
        _override.append(self.flag)

    def __exit__(self, *exc):
        _override.pop()


def _fnptr(f) -> int:
    return ctypes.cast(f, c_void_p).value


class Program:
    """The operation list of one run. ``members``: (component, rate, gather, out_slice, name,
    affine (factor, offset) or None) in plan order; ``jacobi``: every set, every step, every
    get per step, else per instance (Gauss-Seidel without iterated loops)."""

    def __init__(self, members, h: float, jacobi: bool):
        self.keep = []  # numpy arrays the ops point into
        self.names, self.kinds = [], []
        self.values = {}  # id(op) -> (variable names, FMI type, buffer, z indices, factor, offset)
        ops = []

        def arr(a, dtype):
            a = np.ascontiguousarray(a, dtype=dtype)
            self.keep.append(a)
            return a.ctypes.data

        per = []
        for comp, rate, gather, out_slice, name, affine in members:
            fmi3 = comp.fmi == 3
            sets, gets = [], []
            for fn, t, pos, vr, buf, p_vr, p_buf, n in comp._fast_in:
                op = Op(OP_SET, rate, fmi3, _TYPES[buf.dtype], _fnptr(fn), comp._comp, vr.ctypes.data, n,
                        buf.ctypes.data, arr(gather[pos], np.int64), None, None, 0.0)
                if affine is not None:
                    op.factor, op.offset = arr(affine[0][pos], np.float64), arr(affine[1][pos], np.float64)
                self.keep += [vr, buf]
                sets.append(op)
                self.values[id(op)] = ([comp.bound_inputs[p] for p in pos], t, buf, gather[pos],
                                       None if affine is None else affine[0][pos], None if affine is None else affine[1][pos])
            for fn, t, pos, vr, buf, p_vr, p_buf, n in comp._fast_out:
                gets.append(Op(OP_GET, rate, fmi3, _TYPES[buf.dtype], _fnptr(fn), comp._comp, vr.ctypes.data, n,
                               buf.ctypes.data, arr(out_slice.start + pos, np.int64), None, None, 0.0))
                self.values[id(gets[-1])] = ([comp.bound_outputs[p] for p in pos], t, buf, None, None, None)
                self.keep += [vr, buf]
            step = Op(OP_STEP3 if fmi3 else OP_STEP2, rate, fmi3, 0, _fnptr(comp._c_step), comp._comp,
                      None, 0, None, None, None, None, rate * h)
            per.append((name, sets, step, gets))
        if jacobi:
            order = ([(n, "set", o) for n, s, _, _ in per for o in s] + [(n, "step", st) for n, _, st, _ in per]
                     + [(n, "get", o) for n, _, _, g in per for o in g])
        else:
            order = [x for n, s, st, g in per for x in [(n, "set", o) for o in s] + [(n, "step", st)]
                     + [(n, "get", o) for o in g]]
        self.meta = []
        for n, kind, op in order:
            self.names.append(n)
            self.kinds.append(kind)
            self.meta.append(self.values.get(id(op)))
            ops.append(op)
        del self.values
        self.ops = (Op * max(len(ops), 1))(*ops)
        self.n_ops = len(ops)


def usable(comps: dict, groups, profile: bool) -> bool:
    """True if the kernel can step this plan: every instance an FMU, no iterated loop, no profile."""
    from .fmu import FmuComponent
    if profile or not enabled() or any(len(g) > 1 for g in groups):
        return False
    if not all(isinstance(c, FmuComponent) and getattr(c, "_comp", None) for c in comps.values()):
        return False
    return library() is not None


# -- real-time pacing ----------------------------------------------------------------------------
PACING = {"tolerance": 0.0, "spin": 200e-6, "priority": 0, "lock_memory": False}
"""How kernel runs with ``realtime`` pace (``configure``): tolerance [s]: a step is a deadline
miss when it ends more than this after its deadline (0: any lateness is a miss); spin [s]:
sleep (clock_nanosleep to the absolute deadline minus spin), then spin to the deadline;
priority: SCHED_FIFO priority for the run (0: the scheduler as it is); lock_memory: mlockall."""
_last = threading.local()


def configure(**kw) -> dict:
    """Set PACING keys (tolerance, spin, priority, lock_memory); returns the previous values.
    Environment defaults: CO_SIM_RT_TOLERANCE [s], CO_SIM_RT_SPIN [s], CO_SIM_RT_PRIORITY,
    CO_SIM_RT_MLOCK=1."""
    old = dict(PACING)
    for k, v in kw.items():
        if k not in PACING:
            raise KeyError(f"pacing has no setting {k!r} (one of {', '.join(PACING)})")
        if k in ("tolerance", "spin") and not (float(v) >= 0 and np.isfinite(float(v))):
            raise ValueError(f"pacing {k} must be a finite number of seconds >= 0, got {v!r}")
        if k == "priority" and not 0 <= int(v) <= 99:
            raise ValueError(f"pacing priority must be 0 (off) or a SCHED_FIFO priority 1..99, got {v!r}")
        PACING[k] = type(PACING[k])(v)
    return old


for _k, _env in (("tolerance", "CO_SIM_RT_TOLERANCE"), ("spin", "CO_SIM_RT_SPIN"), ("priority", "CO_SIM_RT_PRIORITY"),
                 ("lock_memory", "CO_SIM_RT_MLOCK")):
    if os.environ.get(_env):
        try:
            configure(**{_k: os.environ[_env] == "1" if _k == "lock_memory" else os.environ[_env]})
        except (ValueError, KeyError) as _e:
            warnings.warn(f"co_sim: {_env}={os.environ[_env]!r} ignored ({_e})", RuntimeWarning)


def last_run() -> dict:
    """Pacing of this thread's last real-time kernel run: tolerance, steps, misses, lateness and
    wake (arrays [s], per step), wall0, and what became of SCHED_FIFO / mlockall (notes)."""
    return getattr(_last, "info", {})


def _rt_enter(priority: int, lock: bool):
    """SCHED_FIFO at priority and mlockall if asked; (undo, notes). A refusal is a note, not an error."""
    notes, undo = [], []
    if priority:
        try:
            old = os.sched_getscheduler(0), os.sched_getparam(0)
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
            undo.append(lambda: os.sched_setscheduler(0, old[0], old[1]))
            notes.append(f"SCHED_FIFO priority {priority}")
        except (OSError, AttributeError) as e:
            notes.append(f"SCHED_FIFO refused ({getattr(e, 'strerror', None) or e})")
    if lock:
        libc = ctypes.CDLL(None, use_errno=True)
        if libc.mlockall(3) == 0:   # MCL_CURRENT | MCL_FUTURE
            undo.append(lambda: libc.munlockall())
            notes.append("mlockall")
        else:
            notes.append(f"mlockall refused ({os.strerror(ctypes.get_errno())})")
    return undo, notes


def run(program: Program, z, recorder, rec_idx, t0, h, n_steps, every, realtime, rt_factor, watch_idx,
        peak, on_failure):
    """Step the whole run in C, flushing the recorder whenever its buffer fills; returns
    (deadline misses, worst lateness [s], peak |loop value|, each step's wall-clock lateness [s]
    (empty without realtime)). ``on_failure(name, kind, k, status)``
    raises the StepFailed of a failed call."""
    lib = library()
    rec_idx = np.ascontiguousarray(rec_idx, dtype=np.int64)
    watch = np.ascontiguousarray(watch_idx if watch_idx is not None else [], dtype=np.int64)
    r = Run(k=0, n_steps=n_steps, every=every, row=recorder.i, rows=recorder.chunk, t0=t0, h=h,
            realtime=int(bool(realtime)), rt_factor=rt_factor, wall0=lib.wmr_kernel_clock(), peak=peak)
    lateness = np.zeros(n_steps if realtime else 0)
    wake = np.zeros(n_steps if realtime else 0)
    undo, notes = [], []
    if realtime:
        r.lateness, r.wake = lateness.ctypes.data, wake.ctypes.data
        r.tolerance, r.spin = PACING["tolerance"], PACING["spin"]
        undo, notes = _rt_enter(PACING["priority"], PACING["lock_memory"])
        r.wall0 = lib.wmr_kernel_clock()
    buf = recorder.buf
    assert buf.dtype == np.float64 and buf.flags.c_contiguous and buf.shape[1] == len(rec_idx) + 1
    try:
        return _loop(lib, program, z, recorder, rec_idx, watch, buf, r, lateness, on_failure)
    finally:
        for u in reversed(undo):
            u()
        if realtime:
            _last.info = {"tolerance": r.tolerance, "spin": r.spin, "steps": int(r.k), "misses": int(r.misses),
                          "lateness": lateness[:int(r.k)], "wake": wake[:int(r.k)], "wall0": r.wall0,
                          "notes": notes}


def _loop(lib, program, z, recorder, rec_idx, watch, buf, r, lateness, on_failure):
    while True:
        rc = lib.wmr_kernel_run(program.ops, program.n_ops, z.ctypes.data, buf.ctypes.data, buf.shape[1],
                                rec_idx.ctypes.data, len(rec_idx), watch.ctypes.data, len(watch), ctypes.byref(r))
        recorder.i = int(r.row)
        if rc == 1:
            recorder.flush()
            r.row = recorder.i
            continue
        if rc == 2 and r.status == EXCHANGE:
            raise _refused(program, int(r.failed_op), int(r.bad), z, r.t0 + int(r.k) * r.h)
        if rc == 2:
            i = int(r.failed_op)
            on_failure(program.names[i], program.kinds[i], int(r.k), int(r.status))
        return int(r.misses), float(r.late_max), float(r.peak), lateness


def _refused(program, i, j, z, t):
    """The ExchangeError of value j of op i (the kernel refused it at time t [s])."""
    from . import exchange
    names, ftype, buf, idx, factor, offset = program.meta[i]
    if program.kinds[i] == "get":
        e = exchange.refuse_output(program.names[i], names, range(len(names)), buf, ftype, j)
    else:
        v = z[idx[j]]
        if factor is not None:
            v = v * factor[j]
            v = v + offset[j]
        vals = np.zeros(len(names))
        vals[j] = v
        e = exchange.refuse_input(program.names[i], names, range(len(names)), vals, buf.dtype, ftype, j)
    return e.locate(t)


# -- a chunk of runs (co_sim.batch.prepared.PreparedSystem.run_chunk) -----------------------------
class ParSet(ctypes.Structure):
    _fields_ = [("fn", c_void_p), ("vr", c_void_p), ("n", c_int64), ("vals", c_void_p), ("stride", c_int64)]


class Inst(ctypes.Structure):
    _fields_ = [("fmi3", c_int32), ("n_par", c_int32), ("comp", c_void_p), ("reset", c_void_p),
                ("setup", c_void_p), ("enter", c_void_p), ("exit_init", c_void_p), ("terminate", c_void_p),
                ("par", c_void_p)]


class Batch(ctypes.Structure):
    _fields_ = [("n_runs", c_int64), ("run", c_int64), ("n_inst", c_int64), ("inst", c_void_p),
                ("seq_all", c_void_p), ("n_all", c_int64), ("seq_x", c_void_p), ("n_x", c_int64),
                ("start", c_double), ("stop", c_double), ("stop_defined", c_int32), ("fmi3", c_int32),
                ("n_z", c_int64), ("z", c_void_p), ("before", c_void_p), ("rows", c_int64), ("rec", c_void_p),
                ("phase", c_int32), ("status", c_int32), ("f_inst", c_int64), ("f_op", c_int64), ("f_k", c_int64)]


BATCH_PHASES = {1: "reset", 2: "setupExperiment", 3: "setting parameters", 4: "enterInitializationMode",
                5: "the initialisation exchange", 6: "exitInitializationMode", 7: "stepping"}


def batch_function():
    """``wmr_kernel_batch`` of the loaded library (None without one)."""
    lib = library()
    if lib is None:
        return None
    f = lib.wmr_kernel_batch
    if f.argtypes is None:
        f.restype = ctypes.c_int
        f.argtypes = [c_void_p, c_int64, ctypes.POINTER(Batch), c_void_p, c_int64, ctypes.POINTER(Run)]
    return f
