"""Mapping file: which messages and signals of a DBC feed which estimator input.

A mapping is a TOML file (paths inside it are relative to the file)::

    dbc = "../dbc/wmr.dbc"

    [drive]
    odometry = "DiffDriveOdometry"           # a class of wmr_fmu.models.odometry
    params = { r = 0.05, L = 0.3, cpr = 4096, bits = 16 }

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

    [message.WMR_ENC_01]                     # protection of a received message (all optional)
    counter = "Counter"                      # rolling counter; width = its DBC length
    checksum = "CRC"                         # byte-aligned 8-bit signal
    checksum_algorithm = "crc8_sae_j1850"    # or crc8_autosar
    data_id = true                           # arbitration id appended to the checksummed bytes
    timestamp = "SensorTime"                 # sensor clock; wraps at 2^length raw units
    timeout = 0.03                           # [s] stale after this; default 3 DBC cycle times

    [output]                                 # frames the bridge sends (optional)
    pose = "WMR_ODOM_POSE"
    twist = "WMR_ODOM_TWIST"
    status = "WMR_STATUS"

Wheel messages without a ``timestamp`` use the frame's reception time; then all
wheels must sit in one message (nothing else could group them into one sample).
"""

from __future__ import annotations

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


@dataclass
class Protection:
    """Per-message checks, resolved against the DBC."""
    counter: str | None = None
    counter_bits: int = 0
    checksum: str | None = None
    checksum_byte: int = 0
    checksum_algorithm: str = "crc8_sae_j1850"
    data_id: bool = True
    timestamp: str | None = None
    timestamp_bits: int = 0
    timestamp_scale: float = 1.0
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

    @property
    def wheel_messages(self) -> list[str]:
        """Messages carrying wheel counts, in first-use order."""
        return list(dict.fromkeys(w.message for w in self.wheels))

    @property
    def input_messages(self) -> list[str]:
        return list(dict.fromkeys([w.message for w in self.wheels] + [a.message for a in self.aux]))

    def message(self, name: str):
        return self.db.get_message_by_name(name)

    def estimator(self):
        """A fresh estimator: ``wmr_fmu.models.odometry.<odometry>(**params)``."""
        from wmr_fmu.models import odometry
        cls = getattr(odometry, self.odometry, None)
        if cls is None:
            raise ValueError(f"{self._where()}: drive.odometry names no class of "
                             f"wmr_fmu.models.odometry: {self.odometry!r}")
        return cls(**self.params)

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


def from_dict(raw: dict, path: Path | None = None) -> BridgeMap:
    where = f"mapping file {path}" if path else "mapping"
    base = path.parent if path else Path.cwd()
    dbc = raw.get("dbc")
    if dbc is None:
        dbc_path = DEFAULT_DBC
    else:
        dbc_path = (base / dbc).resolve()
    try:
        db = cantools.database.load_file(str(dbc_path))
    except FileNotFoundError:
        _fail(where, f"dbc file {dbc_path} does not exist")
    except Exception as e:  # cantools raises several parse error types
        _fail(where, f"dbc file {dbc_path} does not load in cantools: {e}")

    drive = raw.get("drive")
    if not isinstance(drive, dict) or "odometry" not in drive:
        _fail(where, "needs a [drive] table with odometry = \"<class in wmr_fmu.models.odometry>\"")
    params = dict(drive.get("params", {}))

    def sources(key, need):
        items = raw.get(key, [])
        if need and not items:
            _fail(where, f"needs at least one [[{key}]] entry")
        out = []
        for i, s in enumerate(items):
            missing = [k for k in ("name", "message", "signal") if k not in s]
            if missing:
                _fail(where, f"[[{key}]] entry {i + 1} lacks {', '.join(missing)}")
            try:
                msg = db.get_message_by_name(s["message"])
            except KeyError:
                _fail(where, f"[[{key}]] {s['name']!r}: message {s['message']!r} is not in {dbc_path.name}")
            if s["signal"] not in [g.name for g in msg.signals]:
                _fail(where, f"[[{key}]] {s['name']!r}: message {s['message']!r} has no signal "
                             f"{s['signal']!r} (it has {', '.join(g.name for g in msg.signals)})")
            scale = s.get("scale", 1.0)
            if not isinstance(scale, (int, float)) or not math.isfinite(scale) or scale == 0:
                _fail(where, f"[[{key}]] {s['name']!r}: scale must be a finite non-zero number, got {scale!r}")
            kind = s.get("kind", "ticks")
            if key == "wheel" and kind not in ("ticks", "speed"):
                _fail(where, f"[[wheel]] {s['name']!r}: kind must be 'ticks' or 'speed', got {kind!r}")
            out.append(Source(s["name"], s["message"], s["signal"], float(scale), kind))
        return out

    wheels = sources("wheel", True)
    aux = sources("aux", False)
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

    names = [w.name for w in wheels] + [a.name for a in aux]
    dup = {n for n in names if names.count(n) > 1}
    if dup:
        _fail(where, f"input names must be unique, repeated: {', '.join(sorted(dup))}")

    prot = {}
    tables = raw.get("message", {})
    for name in tables:
        if name not in [w.message for w in wheels] + [a.message for a in aux]:
            _fail(where, f"[message.{name}] protects a message no [[wheel]] or [[aux]] uses")
    for name in dict.fromkeys([w.message for w in wheels] + [a.message for a in aux]):
        prot[name] = _protection(where, db.get_message_by_name(name), tables.get(name, {}))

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

    output = dict(raw.get("output", {}))
    for key, msg in output.items():
        if key not in ("pose", "twist", "status"):
            _fail(where, f"[output] key must be pose, twist or status, got {key!r}")
        try:
            db.get_message_by_name(msg)
        except KeyError:
            _fail(where, f"[output] {key} = {msg!r} is not a message of {dbc_path.name}")
    return BridgeMap(path, db, drive["odometry"], params, wheels, aux, prot, output)


def _protection(where: str, msg, t: dict) -> Protection:
    known = {"counter", "checksum", "checksum_algorithm", "data_id", "timestamp", "timeout"}
    extra = set(t) - known
    if extra:
        _fail(where, f"[message.{msg.name}] unknown keys {', '.join(sorted(extra))} "
                     f"(known: {', '.join(sorted(known))})")
    p = Protection()
    sigs = {s.name: s for s in msg.signals}

    def signal(key):
        name = t.get(key)
        if name is not None and name not in sigs:
            _fail(where, f"[message.{msg.name}] {key} = {name!r} is not a signal of {msg.name}")
        return name

    p.counter = signal("counter")
    if p.counter:
        p.counter_bits = sigs[p.counter].length
    p.checksum = signal("checksum")
    if p.checksum:
        s = sigs[p.checksum]
        if s.length != 8 or s.start % 8 or s.byte_order != "little_endian":
            _fail(where, f"[message.{msg.name}] checksum {s.name!r} must be one whole byte")
        p.checksum_byte = s.start // 8
        p.checksum_algorithm = t.get("checksum_algorithm", "crc8_sae_j1850")
        try:
            _crc.algorithm(p.checksum_algorithm)
        except ValueError as e:
            _fail(where, f"[message.{msg.name}] {e}")
        p.data_id = bool(t.get("data_id", True))
    p.timestamp = signal("timestamp")
    if p.timestamp:
        s = sigs[p.timestamp]
        if s.is_signed or s.offset != 0:
            _fail(where, f"[message.{msg.name}] timestamp {s.name!r} must be unsigned without offset")
        p.timestamp_bits, p.timestamp_scale = s.length, float(s.scale)
    timeout = t.get("timeout")
    if timeout is None:
        timeout = 3 * msg.cycle_time / 1000.0 if msg.cycle_time else math.inf
    if not isinstance(timeout, (int, float)) or not timeout > 0:
        _fail(where, f"[message.{msg.name}] timeout must be > 0 s, got {timeout!r}")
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
