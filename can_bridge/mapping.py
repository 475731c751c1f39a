"""Mapping file: which messages and signals of a DBC feed which estimator input.

A mapping is a TOML file (paths inside it are relative to the file)::

    dbc = "../dbc/wmr.dbc"

    [drive]
    odometry = "DiffDriveOdometry"           # a class of wmr_fmu.models.odometry
    params = { r = 0.05, L = 0.3, cpr = 4096, bits = 16 }   # checked against the class
    max_wheel_speed = 40.0                   # [rad/s] plausibility bound (default 60 m/s / r);
                                             # [[wheel]] max_speed overrides it per wheel

    [[wheel]]                                # estimator counts, in this order
    name = "L"
    message = "WMR_ENC_01"
    signal = "Ticks0"                        # raw integer counts, wrapping at `bits`
    # kind = "speed"; scale = 0.868          # or a wheel-speed signal: scale to rad/s; the
                                             # bridge integrates it (trapezoid over sensor
                                             # time) into counts at the estimator's cpr

    [[aux]]                                  # keyword inputs of update(), sample-and-hold
    name = "alpha"
    message = "WMR_STEER"
    signal = "Alpha"
    scale = 1.0                              # estimator unit per DBC physical unit
    offset = 0.0                             # value = physical * scale + offset (every signal)

    # vehicles (docs/can_vehicles.md): a [[wheel]] may take
    # direction = { message = "WHL_PUL", signal = "WHL_DIR_RL", forward = "FWD", reverse = "REV" }
    [direction]                              # or one gear/reverse signal for every wheel
    message = "TCU_GEAR"
    signal = "GEAR_R"
    reverse = 1                              # raw values or VAL_ names; one or a list
    [start]                                  # pose at the first sample (CLI --start overrides)
    x = 0.0                                  # [m]; y [m], phi [rad] alike
    [gyro]                                   # yaw rate fused by wmr_fmu.models.fusion.GyroOdometry
    message = "YRS_YAW"
    signal = "YAW_RATE"
    scale = 0.017453292519943295             # rad/s (CCW positive) per DBC unit; offset, bias,
    mode = "fused"                           # bias_sigma, noise_density, bias_walk, window; or "gyro"

    [message.WMR_ENC_01]                     # protection of a received message (all optional)
    counter = "Counter"                      # rolling counter; width = its DBC length
    checksum = "CRC"                         # byte-aligned 8/16-bit signal, Intel or Motorola
    checksum_algorithm = "crc8_sae_j1850"    # a crc.ALGORITHMS name, { width = 8, poly = 0x1D, ... }
                                             # or "package.module:function" (docs/can_checksums.md)
    data_id = true                           # arbitration id appended to the checksummed bytes
    timestamp = "SensorTime"                 # sensor clock; wraps at 2^length raw units
                                             # (timestamp_unit = "ms" / timestamp_scale = 0.001 override)
    timeout = 0.03                           # [s] stale after this; default 3 DBC cycle times

    [output]                                 # frames the bridge sends (optional; never an input)
    pose = "WMR_ODOM_POSE"
    twist = "WMR_ODOM_TWIST"
    status = "WMR_STATUS"

    [gate]                                   # plausibility gate (all optional, see bridge.py)
    max_time_step = 10                       # [cycle times] largest sensor-time step per frame
    resync_frames = 5                        # agreeing rejected frames that resynchronise
    tick_margin = 2                          # [counts] on top of the speed bound
    bus_off_timeout = 0.5                    # [s] live: reopen after bus-off this long

Every key is checked (type, range, unknown keys with the closest name
suggested); one signal feeds one input; no input reads a message's counter,
checksum or timestamp signal.

Wheel messages without a ``timestamp`` use the frame's reception time; then all
wheels must sit in one message (nothing else could group them into one sample).
"""

from __future__ import annotations

import difflib
import json
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import can
import cantools

from . import crc as _crc

HERE = Path(__file__).resolve().parent
DEFAULT_DBC = HERE / "dbc" / "wmr.dbc"
MAPS = HERE / "maps"


@dataclass(frozen=True)
class Source:
    """One estimator input: signal ``signal`` of message ``message``."""
    name: str
    message: str
    signal: str
    scale: float = 1.0
    kind: str = "ticks"       # wheels: "ticks" (wrapped counts) or "speed" (rad/s after scale)
    max_speed: float | None = None  # wheels: plausible |wheel speed| bound [rad/s] (None: the drive's)
    offset: float = 0.0       # value = DBC physical value * scale + offset (estimator unit)
    direction: "Direction | None" = None  # wheels: the signal giving the sign of an unsigned speed/counter


@dataclass(frozen=True)
class Direction:
    """Sign of an unsigned wheel speed or pulse counter: raw values of ``message.signal``.

    A raw value in ``reverse`` means backwards; in ``forward`` (or, with ``forward``
    empty, any value not in ``reverse``) forwards; any other value holds the last sign."""
    message: str
    signal: str
    forward: frozenset = frozenset()
    reverse: frozenset = frozenset()

    def sign(self, raw, last: int = 1) -> int:
        if raw in self.reverse:
            return -1
        if raw in self.forward or not self.forward:
            return 1
        return last


@dataclass(frozen=True)
class Gyro:
    """Yaw-rate sensor (mapping table ``[gyro]``) fused with the wheels by
    ``wmr_fmu.models.fusion.GyroOdometry``: rate [rad/s, CCW positive] =
    DBC physical value * scale + offset; ``bias`` [rad/s] is the filter's initial
    bias estimate (subtracted), ``bias_sigma`` its standard deviation."""
    message: str
    signal: str
    scale: float = 1.0
    offset: float = 0.0
    bias: float = 0.0
    bias_sigma: float = 0.01
    noise_density: float = 1e-3   # [rad/s/sqrt(Hz)]
    bias_walk: float = 1e-5       # [rad/s/sqrt(s)]
    mode: str = "fused"
    window: float = 0.0           # [s] bias measured from the wheels over this long (0: every sample)


@dataclass(frozen=True)
class Gate:
    """Plausibility gate of the bridge (mapping table ``[gate]``)."""
    max_time_step: float = 10.0   # a frame's sensor time may advance by at most this many cycle times
    resync_frames: int = 5        # consecutive agreeing frames that resynchronise the sensor clock
    tick_margin: int = 2          # [counts] added to the speed bound (quantisation, sampling jitter)
    bus_off_timeout: float = 0.5  # [s] live: reopen the bus after bus-off lasting this long


DEFAULT_RIM_SPEED = 60.0  # [m/s] default wheel-rim speed bound: max_wheel_speed = this / r


@dataclass
class Protection:
    """Per-message checks, resolved against the DBC."""
    counter: str | None = None
    counter_bits: int = 0
    checksum: str | None = None
    checksum_byte: int = 0                      # first (lowest) payload byte of the checksum
    checksum_algorithm: str | dict = "crc8_sae_j1850"  # a crc.ALGORITHMS name, a parameter table, "mod:func"
    data_id: bool | int | list = True           # True: arbitration id; int: that id; list: E2E P2 by counter
    checksum_covers: tuple | None = None        # payload bytes covered, in order (None: all but the checksum's)
    data_id_position: str = "end"               # data-id bytes after ("end") or before ("start") the data
    timestamp: str | None = None
    timestamp_bits: int = 0
    timestamp_scale: float = 1.0                # [s] per raw tick of the timestamp signal
    timeout: float = math.inf


@dataclass
class BridgeMap:
    path: Path | None
    db: cantools.database.can.Database
    odometry: str
    params: dict
    wheels: list[Source]
    aux: list[Source] = field(default_factory=list)
    protection: dict[str, Protection] = field(default_factory=dict)
    output: dict[str, str] = field(default_factory=dict)
    gate: Gate = field(default_factory=Gate)
    start: tuple | None = None     # [m, m, rad] pose at the first sample (None: 0, 0, 0)
    gyro: Gyro | None = None

    @property
    def directed(self) -> bool:
        """Tick wheels carry a direction signal: the counters count up whichever way the wheel turns."""
        return any(w.direction is not None for w in self.wheels if w.kind == "ticks")

    @property
    def wheel_messages(self) -> list[str]:
        """Messages carrying wheel counts, in first-use order."""
        return list(dict.fromkeys(w.message for w in self.wheels))

    @property
    def input_messages(self) -> list[str]:
        return list(dict.fromkeys([w.message for w in self.wheels] + [a.message for a in self.aux]
                                  + [w.direction.message for w in self.wheels if w.direction]
                                  + ([self.gyro.message] if self.gyro else [])))

    def message(self, name: str):
        return self.db.get_message_by_name(name)

    def estimator(self):
        """A fresh estimator: ``wmr_fmu.models.odometry.<odometry>(**params)``."""
        from wmr_fmu.models.odometry import ESTIMATORS
        cls = ESTIMATORS.get(self.odometry)
        if cls is None:
            raise ValueError(f"{self._where()}: drive.odometry must be one of {', '.join(ESTIMATORS)}, "
                             f"got {self.odometry!r}")
        params = dict(self.params)
        if self.directed:  # direction-signed increments span 2^bits each way: one more bit of range
            params["bits"] = params["bits"] + 1
        odo = cls(**params)
        if self.gyro is None:
            return odo
        from wmr_fmu.models.fusion import GyroOdometry
        g = self.gyro
        return GyroOdometry(odo, g.noise_density, g.bias_walk, bias0=g.bias, bias_sigma0=g.bias_sigma, mode=g.mode,
                            window=g.window)

    def _where(self) -> str:
        return f"mapping file {self.path}" if self.path else "mapping"


def _fail(where: str, text: str):
    raise ValueError(f"{where}: {text}")


def load(path) -> BridgeMap:
    """Read and check a mapping file; every error names the file and the entry."""
    path = Path(path)
    try:
        raw = tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise ValueError(f"mapping file {path} does not exist") from None
    except tomllib.TOMLDecodeError as e:
        raise ValueError(f"mapping file {path} is not valid TOML: {e}") from None
    return from_dict(raw, path)


_TOP = ("dbc", "drive", "wheel", "aux", "message", "output", "gate", "start", "direction", "gyro")
_DRIVE = ("odometry", "params", "max_wheel_speed")
_WHEEL = ("name", "message", "signal", "kind", "scale", "offset", "max_speed", "direction")
_AUX = ("name", "message", "signal", "scale", "offset")
_DIRECTION = ("message", "signal", "forward", "reverse")
_START = ("x", "y", "phi")
_GYRO = ("message", "signal", "scale", "offset", "bias", "bias_sigma", "noise_density", "bias_walk", "mode",
         "window")
_OUTPUT = ("pose", "twist", "status")
_GATE = {"max_time_step": (float, 1.0), "resync_frames": (int, 2), "tick_margin": (int, 0),
         "bus_off_timeout": (float, 0.0)}


def _suggest(key, known) -> str:
    close = difflib.get_close_matches(str(key), list(known), n=1)
    return f" (did you mean {close[0]!r}?)" if close else ""


def _keys(where, table, d, known):
    """Refuse keys of ``d`` not in ``known``, suggesting the closest."""
    for k in d:
        if k not in known:
            _fail(where, f"{table}: unknown key {k!r}{_suggest(k, known)}; known: {', '.join(known)}")


def _table(where, name, v):
    if not isinstance(v, dict):
        _fail(where, f"{name} must be a table, got {type(v).__name__} {v!r}")
    return v


def _number(where, key, v, *, positive=False, minimum=None, integer=False):
    """A TOML number (never a bool or a string) within the given range."""
    ok = isinstance(v, int) if integer else isinstance(v, (int, float))
    if isinstance(v, bool) or not ok or (not integer and not math.isfinite(v)):
        what = "an integer" if integer else "a finite number"
        _fail(where, f"{key} must be {what}, got {type(v).__name__} {v!r}")
    if positive and not v > 0:
        _fail(where, f"{key} must be > 0, got {v!r}")
    if minimum is not None and v < minimum:
        _fail(where, f"{key} must be >= {minimum}, got {v!r}")
    return v


def _string(where, key, v):
    if not isinstance(v, str) or not v:
        _fail(where, f"{key} must be a non-empty string, got {type(v).__name__} {v!r}")
    return v


def _estimator_params(where, name, params):
    """Check ``drive.params`` against the estimator class's signature and build it once."""
    import inspect

    from wmr_fmu.models.odometry import ESTIMATORS
    if not isinstance(name, str) or name not in ESTIMATORS:
        _fail(where, f"drive.odometry must be one of {', '.join(ESTIMATORS)}, got {name!r}"
                     f"{_suggest(name, ESTIMATORS) if isinstance(name, str) else ''}")
    cls = ESTIMATORS[name]
    sig = {k: v for k, v in inspect.signature(cls.__init__).parameters.items() if k != "self"}
    _keys(where, f"drive.params of {name}", params, tuple(sig))
    missing = [k for k, v in sig.items() if v.default is inspect.Parameter.empty and k not in params]
    if missing:
        _fail(where, f"drive.params of {name} lacks {', '.join(missing)} (takes {', '.join(sig)})")
    for k, v in params.items():
        default = sig[k].default
        if k in ("bits", "cpr", "n"):
            _number(where, f"drive.params.{k}", v, positive=True, integer=True)
        elif isinstance(default, str):
            _string(where, f"drive.params.{k}", v)
        elif default is None or isinstance(default, (int, float)) or default is inspect.Parameter.empty:
            _number(where, f"drive.params.{k}", v)
    try:
        return cls(**params)
    except (ValueError, TypeError) as e:
        _fail(where, f"drive.params of {name}: {e}")


def from_dict(raw: dict, path: Path | None = None) -> BridgeMap:
    where = f"mapping file {path}" if path else "mapping"
    base = path.parent if path else Path.cwd()
    _keys(where, "top level", raw, _TOP)
    dbc = raw.get("dbc")
    if dbc is None:
        dbc_path = DEFAULT_DBC
    else:
        dbc_path = (base / _string(where, "dbc", dbc)).resolve()
    try:
        db = cantools.database.load_file(str(dbc_path))
    except FileNotFoundError:
        _fail(where, f"dbc file {dbc_path} does not exist")
    except Exception as e:  # cantools raises several parse error types
        _fail(where, f"dbc file {dbc_path} does not load in cantools: {e}")

    drive = raw.get("drive")
    if not isinstance(drive, dict) or "odometry" not in drive:
        _fail(where, "needs a [drive] table with odometry = \"<class in wmr_fmu.models.odometry>\"")
    _keys(where, "[drive]", drive, _DRIVE)
    params = dict(_table(where, "drive.params", drive.get("params", {})))
    est = _estimator_params(where, drive["odometry"], params)
    drive_speed = drive.get("max_wheel_speed")
    if drive_speed is not None:
        drive_speed = float(_number(where, "drive.max_wheel_speed [rad/s]", drive_speed, positive=True))

    def sources(key, need):
        items = raw.get(key, [])
        if not isinstance(items, list) or not all(isinstance(s, dict) for s in items):
            _fail(where, f"{key} must be an array of tables [[{key}]], got {items!r}")
        if need and not items:
            _fail(where, f"needs at least one [[{key}]] entry")
        out = []
        for i, s in enumerate(items):
            _keys(where, f"[[{key}]] entry {i + 1}", s, _WHEEL if key == "wheel" else _AUX)
            missing = [k for k in ("name", "message", "signal") if k not in s]
            if missing:
                _fail(where, f"[[{key}]] entry {i + 1} lacks {', '.join(missing)}")
            for k in ("name", "message", "signal"):
                _string(where, f"[[{key}]] entry {i + 1} {k}", s[k])
            try:
                msg = db.get_message_by_name(s["message"])
            except KeyError:
                _fail(where, f"[[{key}]] {s['name']!r}: message {s['message']!r} is not in {dbc_path.name}"
                             f"{_suggest(s['message'], [m.name for m in db.messages])}")
            if s["signal"] not in [g.name for g in msg.signals]:
                _fail(where, f"[[{key}]] {s['name']!r}: message {s['message']!r} has no signal "
                             f"{s['signal']!r} (it has {', '.join(g.name for g in msg.signals)})")
            scale = s.get("scale", 1.0)
            if not isinstance(scale, (int, float)) or isinstance(scale, bool) or not math.isfinite(scale) \
                    or scale == 0:
                _fail(where, f"[[{key}]] {s['name']!r}: scale must be a finite non-zero number, got {scale!r}")
            kind = s.get("kind", "ticks")
            if key == "wheel" and kind not in ("ticks", "speed"):
                _fail(where, f"[[wheel]] {s['name']!r}: kind must be 'ticks' or 'speed', got {kind!r}")
            if kind == "speed" and scale < 0:
                _fail(where, f"[[wheel]] {s['name']!r}: scale of a speed signal must be > 0 "
                             f"(rad/s per DBC unit), got {scale!r}")
            speed = s.get("max_speed", drive_speed)
            if "max_speed" in s:
                speed = float(_number(where, f"[[wheel]] {s['name']!r}: max_speed [rad/s]", s["max_speed"],
                                      positive=True))
            offset = float(_number(where, f"[[{key}]] {s['name']!r}: offset", s.get("offset", 0.0)))
            direction = None
            if "direction" in s:
                direction = _direction(where, f"[[wheel]] {s['name']!r}: direction", db, dbc_path, s["direction"])
            out.append(Source(s["name"], s["message"], s["signal"], float(scale), kind,
                              speed if key == "wheel" else None, offset, direction))
        return out

    wheels = sources("wheel", True)
    aux = sources("aux", False)
    wheels = _directions(where, db, dbc_path, raw, wheels, params.get("bits"))
    start = _start(where, raw["start"]) if "start" in raw else None
    gyro = _gyro(where, db, dbc_path, raw["gyro"]) if "gyro" in raw else None
    bits = params.get("bits")
    for w in wheels:
        if w.kind == "speed":
            continue
        sig = db.get_message_by_name(w.message).get_signal_by_name(w.signal)
        if bits is not None and bits > sig.length:
            _fail(where, f"[[wheel]] {w.name!r}: drive.params.bits = {bits} exceeds the "
                         f"{sig.length}-bit signal {w.message}.{w.signal}")
        if w.scale != 1.0:
            _fail(where, f"[[wheel]] {w.name!r}: tick signals are raw integer counts, scale must be 1")
        if w.offset != 0.0:
            _fail(where, f"[[wheel]] {w.name!r}: tick signals are raw integer counts, offset must be 0")
    if len(wheels) != est.n_wheels:
        _fail(where, f"{type(est).__name__} takes {est.n_wheels} wheel counts [{', '.join(est.wheels)}], "
                     f"the mapping gives {len(wheels)} [[wheel]]")

    names = [w.name for w in wheels] + [a.name for a in aux]
    dup = {n for n in names if names.count(n) > 1}
    if dup:
        _fail(where, f"input names must be unique, repeated: {', '.join(sorted(dup))}")
    used = {}
    for src in wheels + aux:
        key = (src.message, src.signal)
        if key in used:
            _fail(where, f"{src.name!r} and {used[key]!r} both read {src.message}.{src.signal}: "
                         f"one signal per input")
        used[key] = src.name
    extra = [(f"direction of {w.name!r}", w.direction.message, w.direction.signal) for w in wheels if w.direction]
    if gyro is not None:
        extra.append(("[gyro]", gyro.message, gyro.signal))
    for what, m, sig in extra:
        if (m, sig) in used:
            _fail(where, f"{what} reads {m}.{sig}, the signal of input {used[(m, sig)]!r}")
    if gyro is not None and any(what != "[gyro]" and (m, sig) == (gyro.message, gyro.signal)
                                for what, m, sig in extra):
        _fail(where, f"[gyro] reads {gyro.message}.{gyro.signal}, a direction signal")

    prot = {}
    tables = _table(where, "[message]", raw.get("message", {}))
    in_msgs = list(dict.fromkeys([w.message for w in wheels] + [a.message for a in aux] + [m for _, m, _ in extra]))
    for name in tables:
        if name not in in_msgs:
            _fail(where, f"[message.{name}] protects a message no [[wheel]], [[aux]], direction or [gyro] uses")
    for name in in_msgs:
        prot[name] = _protection(where, db.get_message_by_name(name),
                                 _table(where, f"[message.{name}]", tables.get(name, {})))
    for what, m, sig in [(repr(src.name), src.message, src.signal) for src in wheels + aux] + extra:
        p = prot[m]
        role = {p.counter: "rolling counter", p.checksum: "checksum", p.timestamp: "timestamp"}.get(sig)
        if role:
            _fail(where, f"{what} reads {m}.{sig}, the message's {role} signal")

    wheel_msgs = list(dict.fromkeys(w.message for w in wheels))
    if len(wheel_msgs) > 1:
        untimed = [m for m in wheel_msgs if prot[m].timestamp is None]
        if untimed:
            _fail(where, f"wheel counts spread over {', '.join(wheel_msgs)} need a timestamp signal "
                         f"to be grouped into one sample; none given for {', '.join(untimed)}")
        clocks = {(prot[m].timestamp_bits, prot[m].timestamp_scale) for m in wheel_msgs}
        if len(clocks) > 1:
            _fail(where, f"timestamps of {', '.join(wheel_msgs)} must share one sensor clock "
                         f"(same length and scale)")

    output = dict(_table(where, "[output]", raw.get("output", {})))
    inputs = set(prot)
    for key, msg in output.items():
        if key not in _OUTPUT:
            _fail(where, f"[output] key must be pose, twist or status, got {key!r}{_suggest(key, _OUTPUT)}")
        _string(where, f"[output] {key}", msg)
        try:
            db.get_message_by_name(msg)
        except KeyError:
            _fail(where, f"[output] {key} = {msg!r} is not a message of {dbc_path.name}")
        if msg in inputs:
            _fail(where, f"[output] {key} = {msg!r} is an input message of this mapping "
                         f"(the bridge would skip its own input)")
    if len(set(output.values())) < len(output):
        _fail(where, "[output] names one message for two roles")

    g = _table(where, "[gate]", raw.get("gate", {}))
    _keys(where, "[gate]", g, tuple(_GATE))
    gate = {}
    for k, v in g.items():
        typ, lo = _GATE[k]
        _number(where, f"gate.{k}", v, integer=typ is int, minimum=lo)
        if typ is float and not v > 0:
            _fail(where, f"gate.{k} must be > 0, got {v!r}")
        gate[k] = typ(v)
    return BridgeMap(path, db, drive["odometry"], params, wheels, aux, prot, output, Gate(**gate), start, gyro)


def _signal(where, what, db, dbc_path, t):
    """(message, signal) named by table ``t`` (keys message, signal), checked against the DBC."""
    for k in ("message", "signal"):
        if k not in t:
            _fail(where, f"{what} lacks {k}")
        _string(where, f"{what}.{k}", t[k])
    try:
        msg = db.get_message_by_name(t["message"])
    except KeyError:
        _fail(where, f"{what}.message {t['message']!r} is not in {dbc_path.name}"
                     f"{_suggest(t['message'], [m.name for m in db.messages])}")
    names = [g.name for g in msg.signals]
    if t["signal"] not in names:
        _fail(where, f"{what}.signal: message {t['message']!r} has no signal {t['signal']!r}"
                     f"{_suggest(t['signal'], names)} (it has {', '.join(names)})")
    return msg, msg.get_signal_by_name(t["signal"])


def _direction(where, what, db, dbc_path, t) -> Direction:
    """A ``direction`` table: message, signal, forward, reverse (raw values or VAL_ names; one or a list)."""
    t = _table(where, what, t)
    _keys(where, what, t, _DIRECTION)
    msg, sig = _signal(where, what, db, dbc_path, t)
    if "reverse" not in t:
        _fail(where, f"{what} lacks reverse (the raw value(s) meaning backwards)")
    choices = {str(v): int(k) for k, v in (sig.choices or {}).items()}

    def values(key):
        v = t.get(key, [])
        items = v if isinstance(v, list) else [v]
        out = set()
        for x in items:
            if isinstance(x, str) and x in choices:
                out.add(choices[x])
            elif isinstance(x, int) and not isinstance(x, bool):
                out.add(x)
            else:
                known = f"; {sig.name}'s value names: {', '.join(choices)}" if choices else ""
                _fail(where, f"{what}.{key} must be raw integer values of {msg.name}.{sig.name} or their "
                             f"value names, got {x!r}{_suggest(x, choices) if isinstance(x, str) else ''}{known}")
        return frozenset(out)
    fwd, rev = values("forward"), values("reverse")
    if not rev:
        _fail(where, f"{what}.reverse must name at least one value")
    if fwd & rev:
        _fail(where, f"{what}: values {sorted(fwd & rev)} are both forward and reverse")
    return Direction(msg.name, sig.name, fwd, rev)


def _directions(where, db, dbc_path, raw, wheels, bits):
    """Wheels with the top-level ``[direction]`` (a gear/reverse signal) filled in where a wheel has none."""
    import dataclasses
    common = None
    if "direction" in raw:
        common = _direction(where, "[direction]", db, dbc_path, raw["direction"])
        wheels = [w if w.direction else dataclasses.replace(w, direction=common) for w in wheels]
    for w in wheels:
        if w.direction is None:
            continue
        sig = db.get_message_by_name(w.message).get_signal_by_name(w.signal)
        if sig.is_signed or (w.kind == "speed" and sig.offset < 0):
            _fail(where, f"[[wheel]] {w.name!r}: direction signs an unsigned signal; {w.message}.{w.signal} "
                         f"is signed already (drop direction)")
    ticks = [w for w in wheels if w.kind == "ticks"]
    directed = [w.name for w in ticks if w.direction]
    if directed and len(directed) != len(ticks):
        _fail(where, f"tick wheels {', '.join(directed)} have a direction signal, "
                     f"{', '.join(w.name for w in ticks if not w.direction)} none: give all or none")
    if directed and bits is not None and bits >= 64:
        _fail(where, "direction-signed tick counters take drive.params.bits <= 63")
    return wheels


def _start(where, t) -> tuple:
    """``[start]``: x [m], y [m], phi [rad] (each default 0)."""
    t = _table(where, "[start]", t)
    _keys(where, "[start]", t, _START)
    return tuple(float(_number(where, f"start.{k}", t.get(k, 0.0))) for k in _START)


def _gyro(where, db, dbc_path, t) -> Gyro:
    t = _table(where, "[gyro]", t)
    _keys(where, "[gyro]", t, _GYRO)
    msg, sig = _signal(where, "[gyro]", db, dbc_path, t)
    kw = {}
    for k in ("scale", "offset", "bias"):
        if k in t:
            kw[k] = float(_number(where, f"gyro.{k}", t[k]))
    if kw.get("scale", 1.0) == 0:
        _fail(where, "gyro.scale must be a finite non-zero number, got 0")
    for k in ("bias_sigma", "noise_density", "bias_walk", "window"):
        if k in t:
            kw[k] = float(_number(where, f"gyro.{k}", t[k], minimum=0))
    if "mode" in t:
        from wmr_fmu.models.fusion import MODES
        if t["mode"] not in MODES:
            _fail(where, f"gyro.mode must be one of {', '.join(repr(m) for m in MODES)}, got {t['mode']!r}"
                         f"{_suggest(t['mode'], MODES) if isinstance(t['mode'], str) else ''}")
        kw["mode"] = t["mode"]
    return Gyro(msg.name, sig.name, **kw)


_TIME_UNITS = {"s": 1.0, "ms": 1e-3, "us": 1e-6}
_DBC_TIME_UNITS = {**_TIME_UNITS, "µs": 1e-6, "sec": 1.0, "msec": 1e-3}


def _protection(where: str, msg, t: dict) -> Protection:
    known = {"counter", "checksum", "checksum_algorithm", "checksum_bytes", "data_id", "data_id_position",
             "timestamp", "timestamp_scale", "timestamp_unit", "timeout"}
    _keys(where, f"[message.{msg.name}]", t, tuple(sorted(known)))
    p = Protection()
    sigs = {s.name: s for s in msg.signals}
    here = f"[message.{msg.name}]"

    def signal(key):
        name = t.get(key)
        if name is not None:
            _string(where, f"{here} {key}", name)
        if name is not None and name not in sigs:
            _fail(where, f"{here} {key} = {name!r} is not a signal of {msg.name}")
        return name

    def needs(keys, signal_key):
        for k in keys:
            if k in t and not t.get(signal_key):
                _fail(where, f"{here} {k} needs {signal_key} = \"<signal>\" (it says how that signal is read)")

    p.counter = signal("counter")
    if p.counter:
        p.counter_bits = sigs[p.counter].length
    p.checksum = signal("checksum")
    needs(("checksum_algorithm", "checksum_bytes", "data_id", "data_id_position"), "checksum")
    if p.checksum:
        alg = t.get("checksum_algorithm", "crc8_sae_j1850")
        if not isinstance(alg, (str, dict)):
            _fail(where, f"{here} checksum_algorithm must be a name, a parameter table or "
                         f"'package.module:function', got {type(alg).__name__} {alg!r}")
        try:
            resolved = _crc.algorithm(alg)
        except ValueError as e:
            _fail(where, f"{here} checksum_algorithm = {alg!r}: {e}")
        if isinstance(resolved, _crc.Plugin):
            for k in ("checksum_bytes", "data_id", "data_id_position"):
                if k in t:
                    _fail(where, f"{here} {k} does not apply to the plug-in {alg!r} (it gets the whole payload, "
                                 f"the arbitration id and the counter)")
        p.checksum_algorithm = alg
        covers = t.get("checksum_bytes")
        if covers is not None and (not isinstance(covers, list) or not covers):
            _fail(where, f"{here} checksum_bytes must be a non-empty array of payload byte indices, got {covers!r}")
        p.checksum_covers = tuple(covers) if covers is not None else None
        p.data_id = t.get("data_id", True)
        p.data_id_position = t.get("data_id_position", "end")
        try:
            check = _crc.for_message(msg, p)
        except ValueError as e:
            _fail(where, f"{here} {e}")
        p.checksum_byte = min(check.bytes)
    p.timestamp = signal("timestamp")
    needs(("timestamp_scale", "timestamp_unit"), "timestamp")
    if p.timestamp:
        s = sigs[p.timestamp]
        if s.is_signed or s.offset != 0:
            _fail(where, f"{here} timestamp {s.name!r} must be unsigned without offset")
        p.timestamp_bits, p.timestamp_scale = s.length, float(s.scale) * _DBC_TIME_UNITS.get(s.unit or "s", 1.0)
        if "timestamp_scale" in t and "timestamp_unit" in t:
            _fail(where, f"{here} give timestamp_scale (s per raw tick) or timestamp_unit (unit of the DBC "
                         f"value), not both")
        if "timestamp_scale" in t:
            p.timestamp_scale = float(_number(where, f"{here} timestamp_scale [s per raw tick]",
                                              t["timestamp_scale"], positive=True))
        if "timestamp_unit" in t:
            unit = t["timestamp_unit"]
            if unit not in _TIME_UNITS:
                _fail(where, f"{here} timestamp_unit must be one of {', '.join(_TIME_UNITS)}, got {unit!r}")
            p.timestamp_scale = float(s.scale) * _TIME_UNITS[unit]
    timeout = t.get("timeout")
    if timeout is None:
        timeout = 3 * msg.cycle_time / 1000.0 if msg.cycle_time else math.inf
    if isinstance(timeout, bool) or not isinstance(timeout, (int, float)) or not timeout > 0:
        _fail(where, f"{here} timeout must be > 0 s, got {timeout!r}")
    p.timeout = float(timeout)
    return p


def builtin(name: str) -> Path:
    """Path of a mapping shipped in can_bridge/maps (``diffdrive`` -> maps/diffdrive.toml)."""
    p = MAPS / f"{name}.toml"
    if not p.exists():
        have = ", ".join(sorted(q.stem for q in MAPS.glob("*.toml")))
        raise ValueError(f"no built-in mapping {name!r} (have: {have})")
    return p


def bus_config(interface=None, channel=None, bitrate=None, extra=()) -> dict:
    """python-can keyword arguments; with no interface given here or in python-can's
    configuration files/environment, ``socketcan``."""
    cfg = {}
    if interface:
        cfg["interface"] = interface
    if channel:
        cfg["channel"] = channel
    if bitrate:
        cfg["bitrate"] = bitrate
    for kv in extra:
        k, sep, v = kv.partition("=")
        if not sep or not k:
            raise ValueError(f"--bus-option must be KEY=VALUE, got {kv!r}")
        try:
            cfg[k] = json.loads(v)
        except json.JSONDecodeError:
            cfg[k] = v
    if "interface" not in cfg:
        try:
            can.util.load_config(config=dict(cfg))
        except can.CanInterfaceNotImplementedError:
            cfg["interface"] = "socketcan"
    return cfg


def load_map(map_arg, dbc=None) -> BridgeMap:
    """A mapping from a path or a built-in name; ``dbc`` overrides the file's DBC."""
    path = Path(map_arg) if map_arg and (Path(map_arg).exists() or map_arg.endswith(".toml")) \
        else builtin(map_arg or "diffdrive")
    if dbc is None:
        return load(path)
    import tomllib
    try:
        raw = tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise ValueError(f"mapping file {path} does not exist") from None
    raw["dbc"] = str(Path(dbc).resolve())
    return from_dict(raw, path)
