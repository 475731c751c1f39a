"""Checksums for frame protection: a table of named algorithms, user parameter sets, plug-ins.

An ``Algorithm`` is a CRC in the Rocksoft/Williams model (width 8 or 16, poly, init, refin,
refout, xorout; MSB-first table, input bytes reflected when refin, the register reflected at
the end when refout), a byte sum or a byte XOR. ``ALGORITHMS`` holds the named ones with the
catalogue's check value over b"123456789" (reveng CRC catalogue, AUTOSAR SWS CRC Library):

======================  =====  ======  ======  =====  ======  ======  =====
name                    width  poly    init    refin  refout  xorout  check
======================  =====  ======  ======  =====  ======  ======  =====
crc8_sae_j1850          8      0x1D    0xFF    no     no      0xFF    0x4B
crc8_autosar (8H2F)     8      0x2F    0xFF    no     no      0xFF    0xDF
crc8h2f_e2e_p2          8      0x2F    0xFF    no     no      0xFF    0xDF
crc8_maxim              8      0x31    0x00    yes    yes     0x00    0xA1
crc16_ccitt_false       16     0x1021  0xFFFF  no     no      0x0000  0x29B1
crc16_arc               16     0x8005  0x0000  yes    yes     0x0000  0xBB3D
sum8 / sum16            8/16   byte sum mod 2^width                   0xDD / 0x01DD
xor8                    8      XOR of the bytes                       0x31
======================  =====  ======  ======  =====  ======  ======  =====

``Checksum`` is the checksum of one message: where its signal sits (any byte-aligned 8- or
16-bit signal, Intel or Motorola), which payload bytes it covers (default: all but its own),
and its data id: none, a 16-bit id (default the arbitration id) appended or prepended as two
little-endian bytes, or an AUTOSAR E2E Profile 2 data-id list (the byte ``list[counter]``
appended after the data). ``check_many`` checks a whole (n, dlc) array of payloads at once.

A plug-in is ``"package.module:function"`` with ``function(data: bytes, *, arbitration_id: int,
counter: int | None) -> int``: ``data`` is the whole payload with the checksum's bytes set to
zero, ``counter`` the raw rolling counter (None without one); it returns the checksum value.
"""

from __future__ import annotations

import importlib
import inspect
from dataclasses import dataclass, field

import numpy as np

CHECK_INPUT = b"123456789"


def _reflect(x: int, width: int) -> int:
    return int(f"{x:0{width}b}"[::-1], 2)


_REF8 = np.array([_reflect(i, 8) for i in range(256)], dtype=np.uint8)
_REF8_BYTES = bytes(_REF8.tolist())


@dataclass(frozen=True)
class Algorithm:
    """A checksum algorithm; ``alg(data) -> int`` and ``alg.many(columns) -> array``.

    kind: "crc", "sum" ((init + sum of bytes) mod 2^width, then ^ xorout) or "xor"
    (init ^ all bytes ^ xorout). check: the value over b"123456789" (None: not published).
    data_id: "list" when the algorithm needs a data-id list (E2E Profile 2), else "any".
    """
    name: str
    width: int
    kind: str = "crc"
    poly: int = 0
    init: int = 0
    refin: bool = False
    refout: bool = False
    xorout: int = 0
    check: int | None = None
    data_id: str = "any"
    _table: np.ndarray = field(default=None, init=False, repr=False, compare=False)
    _list: tuple = field(default=(), init=False, repr=False, compare=False)

    def __post_init__(self):
        if self.width not in (8, 16):
            raise ValueError(f"width must be 8 or 16, got {self.width!r}")
        if self.kind not in ("crc", "sum", "xor"):
            raise ValueError(f"kind must be crc, sum or xor, got {self.kind!r}")
        if self.kind == "xor" and self.width != 8:
            raise ValueError("an xor checksum is 8 bits wide")
        top, mask = 1 << (self.width - 1), (1 << self.width) - 1
        for key in ("poly", "init", "xorout"):
            v = getattr(self, key)
            if isinstance(v, bool) or not isinstance(v, int) or not 0 <= v <= mask:
                raise ValueError(f"{key} must be an integer 0..{mask:#x}, got {v!r}")
        if self.kind == "crc":
            if not self.poly & 1:
                raise ValueError(f"poly must be odd (the x^0 term), got {self.poly:#x}")
            table = []
            for i in range(256):
                reg = i << (self.width - 8)
                for _ in range(8):
                    reg = ((reg << 1) ^ self.poly) & mask if reg & top else (reg << 1) & mask
                table.append(reg)
            object.__setattr__(self, "_table", np.array(table, dtype=np.uint32))
            object.__setattr__(self, "_list", tuple(table))

    @property
    def mask(self) -> int:
        return (1 << self.width) - 1

    def __call__(self, data: bytes) -> int:
        """The checksum of ``data``."""
        if self.kind == "sum":
            return ((self.init + sum(data)) & self.mask) ^ self.xorout
        if self.kind == "xor":
            reg = self.init
            for b in data:
                reg ^= b
            return reg ^ self.xorout
        table, reg = self._list, self.init
        if self.refin:
            data = bytes(data).translate(_REF8_BYTES)
        if self.width == 8:
            for b in data:
                reg = table[reg ^ b]
        else:
            for b in data:
                reg = ((reg << 8) & 0xFFFF) ^ table[(reg >> 8) ^ b]
        if self.refout:
            reg = _reflect(reg, self.width)
        return reg ^ self.xorout

    def many(self, columns: np.ndarray) -> np.ndarray:
        """The checksum of each row of an (n, k) uint8 array, as uint32 (table lookups)."""
        cols = np.asarray(columns, dtype=np.uint8)
        n = cols.shape[0]
        if self.kind == "sum":
            return ((self.init + cols.sum(axis=1, dtype=np.uint64)) & self.mask).astype(np.uint32) ^ self.xorout
        if self.kind == "xor":
            x = np.bitwise_xor.reduce(cols, axis=1) if cols.shape[1] else np.zeros(n, np.uint8)
            return x.astype(np.uint32) ^ (self.init ^ self.xorout)
        if self.width == 8:  # uint8 register: one lookup per column
            t8 = self._table.astype(np.uint8)
            reg = np.full(n, self.init, dtype=np.uint8)
            for col in np.ascontiguousarray(cols.T):
                reg = t8[reg ^ (_REF8[col] if self.refin else col)]
            if self.refout:
                reg = _REF8[reg]
            return reg.astype(np.uint32) ^ np.uint32(self.xorout)
        mask, shift = np.uint32(self.mask), np.uint32(self.width - 8)
        reg = np.full(n, self.init, dtype=np.uint32)
        for col in np.ascontiguousarray(cols.T):
            b = _REF8[col] if self.refin else col
            reg = ((reg << np.uint32(8)) & mask) ^ self._table[((reg >> shift) ^ b) & np.uint32(0xFF)]
        if self.refout:
            if self.width == 8:
                reg = _REF8[reg].astype(np.uint32)
            else:
                reg = (_REF8[reg & 0xFF].astype(np.uint32) << np.uint32(8)) | _REF8[reg >> np.uint32(8)]
        return reg ^ np.uint32(self.xorout)


ALGORITHMS = {a.name: a for a in [
    Algorithm("crc8_sae_j1850", 8, poly=0x1D, init=0xFF, xorout=0xFF, check=0x4B),
    Algorithm("crc8_autosar", 8, poly=0x2F, init=0xFF, xorout=0xFF, check=0xDF),
    Algorithm("crc8h2f_e2e_p2", 8, poly=0x2F, init=0xFF, xorout=0xFF, check=0xDF, data_id="list"),
    Algorithm("crc8_maxim", 8, poly=0x31, refin=True, refout=True, check=0xA1),
    Algorithm("crc16_ccitt_false", 16, poly=0x1021, init=0xFFFF, check=0x29B1),
    Algorithm("crc16_arc", 16, poly=0x8005, refin=True, refout=True, check=0xBB3D),
    Algorithm("sum8", 8, kind="sum", check=0xDD),
    Algorithm("sum16", 16, kind="sum", check=0x01DD),
    Algorithm("xor8", 8, kind="xor", check=0x31),
]}

crc8_sae_j1850 = ALGORITHMS["crc8_sae_j1850"]
crc8_autosar = ALGORITHMS["crc8_autosar"]

_PARAMS = ("width", "kind", "poly", "init", "refin", "refout", "xorout", "check")


def algorithm(spec):
    """The algorithm named ``spec``, a parameter table (dict of ``_PARAMS``) or a plug-in
    ``"package.module:function"``; ValueError says what was expected."""
    if isinstance(spec, dict):
        unknown = [k for k in spec if k not in _PARAMS]
        if unknown:
            raise ValueError(f"checksum algorithm table: unknown key {unknown[0]!r}; known: {', '.join(_PARAMS)}")
        if "width" not in spec:
            raise ValueError("checksum algorithm table needs width = 8 or 16")
        if spec.get("kind", "crc") == "crc" and "poly" not in spec:
            raise ValueError("checksum algorithm table of a crc needs poly")
        for k in ("refin", "refout"):
            if k in spec and not isinstance(spec[k], bool):
                raise ValueError(f"checksum algorithm {k} must be true or false, got {spec[k]!r}")
        kw = {k: v for k, v in spec.items() if k != "check"}
        try:
            alg = Algorithm("user", **kw)
        except ValueError as e:
            raise ValueError(f"checksum algorithm {e}") from None
        if "check" in spec:
            got = alg(CHECK_INPUT)
            if got != spec["check"]:
                raise ValueError(f"checksum algorithm gives {got:#x} over b'123456789', its check = "
                                 f"{spec['check']!r} says otherwise (a parameter is wrong)")
        return alg
    if not isinstance(spec, str) or not spec:
        raise ValueError(f"checksum algorithm must be a name, a parameter table or 'package.module:function', "
                         f"got {spec!r}")
    if ":" in spec:
        return plugin(spec)
    try:
        return ALGORITHMS[spec]
    except KeyError:
        raise ValueError(f"checksum algorithm must be one of {', '.join(ALGORITHMS)} (or a parameter table, "
                         f"or 'package.module:function'), got {spec!r}") from None


@dataclass(frozen=True)
class Plugin:
    """A user checksum ``function(data, *, arbitration_id, counter) -> int`` (see the module doc)."""
    name: str
    function: object


def plugin(spec: str) -> Plugin:
    """Import ``"package.module:function"`` and check it is callable with the documented signature."""
    mod, _, fn = spec.partition(":")
    if not mod or not fn:
        raise ValueError(f"checksum plug-in must be 'package.module:function', got {spec!r}")
    try:
        module = importlib.import_module(mod)
    except Exception as e:  # ImportError or whatever the module raises on import
        raise ValueError(f"checksum plug-in {spec!r}: module {mod!r} does not import: "
                         f"{type(e).__name__}: {e}") from None
    f = module
    for part in fn.split("."):
        f = getattr(f, part, None)
    if not callable(f):
        raise ValueError(f"checksum plug-in {spec!r}: {mod} has no callable {fn!r}")
    try:
        inspect.signature(f).bind(b"", arbitration_id=0, counter=0)
    except TypeError as e:
        raise ValueError(f"checksum plug-in {spec!r} must take (data, *, arbitration_id, counter): {e}") from None
    except ValueError:  # a builtin without a signature: trust it
        pass
    return Plugin(spec, f)


def _positions(signal) -> list[int]:
    from .fastdecode import bit_positions
    return bit_positions(signal.start, signal.length, signal.byte_order)


class Checksum:
    """The checksum of one message (see the module doc); built by ``for_message``."""

    def __init__(self, alg, *, message, signal, covers=None, data_id=True, data_id_position="end",
                 counter=None):
        self.alg, self.message, self.signal = alg, message, signal
        self.length = message.length
        self.arbitration_id = message.frame_id
        pos = _positions(signal)
        msb = [p // 8 for p in pos[::8]]  # byte of each 8-bit group, most significant first
        if signal.length not in (8, 16) or any(pos[8 * i:8 * i + 8] != [8 * b + 7 - j for j in range(8)]
                                               for i, b in enumerate(msb)):
            raise ValueError(f"checksum {signal.name!r} ({signal.length} bits at start bit {signal.start}, "
                             f"{signal.byte_order}) must be one or two whole bytes: 8 or 16 bits from a byte "
                             f"boundary")
        self.bytes = msb                    # payload bytes of the value, most significant first
        self.width = signal.length
        width = getattr(alg, "width", None)
        if width is not None and width != self.width:
            raise ValueError(f"checksum_algorithm {alg.name} is {width} bits wide, the signal "
                             f"{signal.name!r} {self.width}")
        if covers is None:
            covers = [i for i in range(self.length) if i not in msb]
        for i in covers:
            if isinstance(i, bool) or not isinstance(i, int) or not 0 <= i < self.length or i in msb:
                raise ValueError(f"checksum_bytes must list payload bytes 0..{self.length - 1} other than the "
                                 f"checksum's own {sorted(msb)}, got {list(covers)!r}")
        self.covers = list(covers)
        runs = []                           # the covered bytes as slices of contiguous runs
        for i in self.covers:
            if runs and runs[-1][1] == i:
                runs[-1][1] = i + 1
            else:
                runs.append([i, i + 1])
        self._runs = [slice(a, b) for a, b in runs]
        self.counter = counter              # cantools signal of the rolling counter (or None)
        self._counter_pos = _positions(counter) if counter is not None else None
        self.position = data_id_position
        if data_id_position not in ("start", "end"):
            raise ValueError(f"data_id_position must be 'start' or 'end', got {data_id_position!r}")
        need_list = getattr(alg, "data_id", "any") == "list"
        self.id_list = None
        if isinstance(data_id, list):
            if counter is None:
                raise ValueError("data_id as a list is indexed by the counter: give counter = \"<signal>\"")
            n = 1 << counter.length
            if len(data_id) != n or not all(isinstance(x, int) and not isinstance(x, bool) and 0 <= x <= 255
                                            for x in data_id):
                raise ValueError(f"data_id list must hold {n} bytes 0..255 (one per value of the "
                                 f"{counter.length}-bit counter {counter.name!r}), got {data_id!r}")
            self.id_list = bytes(data_id)
            self.id_bytes = b""
        elif need_list:
            raise ValueError(f"checksum_algorithm {alg.name} needs data_id = [...] (the E2E Profile 2 data-id "
                             f"list, one byte per counter value)")
        elif data_id is True:
            self.id_bytes = (self.arbitration_id & 0xFFFF).to_bytes(2, "little")
        elif data_id is False:
            self.id_bytes = b""
        elif isinstance(data_id, int) and 0 <= data_id <= 0xFFFF:
            self.id_bytes = data_id.to_bytes(2, "little")
        else:
            raise ValueError(f"data_id must be true, false, a data id 0..65535 or a list of data-id bytes "
                             f"indexed by the counter, got {type(data_id).__name__} {data_id!r}")
        if isinstance(alg, Plugin):
            try:
                v = alg.function(bytes(self.length), arbitration_id=self.arbitration_id,
                                 counter=0 if counter is not None else None)
            except Exception as e:
                raise ValueError(f"checksum_algorithm = {alg.name!r}: the plug-in fails on an all-zero payload: "
                                 f"{type(e).__name__}: {e}") from None
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or not 0 <= v < 1 << self.width:
                raise ValueError(f"checksum_algorithm = {alg.name!r}: the plug-in must return an int "
                                 f"0..{(1 << self.width) - 1}, "
                                 f"got {v!r}")

    def counter_value(self, data) -> int | None:
        if self._counter_pos is None:
            return None
        v = 0
        for p in self._counter_pos:
            v = (v << 1) | ((data[p >> 3] >> (p & 7)) & 1)
        return v

    def covered(self, data) -> bytes:
        """The bytes the algorithm runs over: data id (start), covered payload bytes, data id (end)."""
        data = bytes(data)
        body = b"".join([data[r] for r in self._runs]) if len(self._runs) != 1 else data[self._runs[0]]
        ident = self.id_bytes if self.id_list is None else bytes([self.id_list[self.counter_value(data)]])
        return ident + body if self.position == "start" else body + ident

    def compute(self, data) -> int:
        """The checksum ``data`` should carry."""
        if isinstance(self.alg, Plugin):
            d = bytearray(data)
            for i in self.bytes:
                d[i] = 0
            v = self.alg.function(bytes(d), arbitration_id=self.arbitration_id, counter=self.counter_value(data))
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)):
                raise TypeError(f"returned {type(v).__name__} {v!r}, not an int")
            return int(v)
        return self.alg(self.covered(data))

    def read(self, data) -> int:
        """The checksum ``data`` carries."""
        if len(self.bytes) == 1:
            return data[self.bytes[0]]
        return (data[self.bytes[0]] << 8) | data[self.bytes[1]]

    def write(self, data: bytearray) -> None:
        """Fill in the checksum of ``data`` (in place)."""
        v = self.compute(data)
        for k, i in enumerate(reversed(self.bytes)):
            data[i] = (v >> (8 * k)) & 0xFF

    def check(self, data) -> bool:
        """The checksum is right. A plug-in that raises or returns a non-int rejects the frame;
        ``plugin_errors`` counts those and the first one is warned about (RuntimeWarning)."""
        if not isinstance(self.alg, Plugin):
            return self.read(data) == self.compute(data)
        try:
            v = self.compute(data)
        except Exception as e:
            self._plugin_failed(data, f"{type(e).__name__}: {e}")
            return False
        return self.read(data) == v

    plugin_errors = 0

    def _plugin_failed(self, data, why):
        self.plugin_errors += 1
        if self.plugin_errors == 1:
            import warnings
            warnings.warn(f"checksum plug-in {self.alg.name!r} failed on {self.message.name} frame "
                          f"{bytes(data).hex()}: {why}; such frames count as bad checksums", RuntimeWarning,
                          stacklevel=3)

    def check_many(self, payloads) -> np.ndarray:
        """bool per row of an (n, >= dlc) uint8 array: its checksum is right (vectorised for
        table algorithms; a plug-in is called frame by frame)."""
        p = np.asarray(payloads, dtype=np.uint8)
        if p.ndim != 2 or p.shape[1] < self.length:
            raise ValueError(f"message {self.message.name}: payloads must be (n, >= {self.length}) bytes, "
                             f"got shape {p.shape}")
        if isinstance(self.alg, Plugin):
            return np.array([self.check(bytes(r)) for r in p[:, :self.length]], dtype=bool)
        n = p.shape[0]
        body = p[:, self.covers]
        if self.id_list is not None:
            w = np.zeros(n, dtype=np.int64)
            for q in self._counter_pos:
                w = (w << 1) | ((p[:, q >> 3] >> (q & 7)) & 1)
            ident = np.frombuffer(self.id_list, dtype=np.uint8)[w][:, None]
        else:
            ident = np.broadcast_to(np.frombuffer(self.id_bytes, dtype=np.uint8), (n, len(self.id_bytes)))
        cols = np.hstack([ident, body] if self.position == "start" else [body, ident])
        carried = np.zeros(n, dtype=np.uint32)
        for i in self.bytes:
            carried = (carried << np.uint32(8)) | p[:, i]
        return self.alg.many(cols) == carried


def for_message(message, protection) -> Checksum:
    """The ``Checksum`` of ``message`` under a mapping's ``Protection``; ValueError if it does not fit."""
    sigs = {s.name: s for s in message.signals}
    alg = algorithm(protection.checksum_algorithm)
    counter = sigs.get(protection.counter) if protection.counter else None
    covers = getattr(protection, "checksum_covers", None)
    return Checksum(alg, message=message, signal=sigs[protection.checksum],
                    covers=None if covers is None else list(covers), data_id=protection.data_id,
                    data_id_position=getattr(protection, "data_id_position", "end"), counter=counter)


def check_many(payloads, checksum: Checksum) -> np.ndarray:
    """``checksum.check_many(payloads)``: bool per frame of an (n, dlc) uint8 array."""
    return checksum.check_many(payloads)


def protected_bytes(data: bytes, crc_byte: int, arbitration_id: int, data_id: bool) -> bytes:
    """The bytes a one-byte checksum at ``crc_byte`` covers by default: the payload less that
    byte, then the arbitration id (2 bytes, little-endian) when ``data_id``."""
    body = bytes(data[:crc_byte]) + bytes(data[crc_byte + 1:])
    if data_id:
        body += (arbitration_id & 0xFFFF).to_bytes(2, "little")
    return body

