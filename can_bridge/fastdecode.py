"""Decode every frame of one message at once: numpy bit-field extraction from the cantools
signal definitions (start bit, length, byte order, sign, IEEE float, scale, offset).

    dec = MessageDecoder(db.get_message_by_name("WMR_ENC_01"))
    raw = dec.raw(payloads)          # {signal: int64 / uint64 / float array}, like decode(scaling=False)
    vals = dec.values(payloads)      # {signal: ints where cantools gives ints, else float64},
                                     #   like decode(decode_choices=False)
    phys = dec.decode(payloads)      # {signal: float64 array}: float64 of cantools' value

``payloads`` is an (n, length) uint8 array (classic CAN or CAN FD). The result equals
cantools' own decode value for value, bit for bit (``tests/can/test_fastdecode.py`` checks
every signal of every DBC in the package and hundreds of random layouts): cantools returns
Python ints for signals with integral scale and offset (``values`` gives int64/uint64, or
Python ints in an object array where 64 bits do not hold the result) and
``raw * scale + offset`` in double precision otherwise (the same two roundings here).
Choices are not looked up (decode_choices=False): map ``raw`` through ``signal.choices``
(cantools keys them by raw value).
Multiplexed messages are refused here (decode those with cantools frame by frame).
"""

from __future__ import annotations

import numpy as np
from cantools.database.conversion import IdentityConversion, LinearIntegerConversion


def bit_positions(start: int, length: int, byte_order: str) -> list[int]:
    """Positions (byte * 8 + bit, bit 0 the LSB of its byte) of a signal's bits, most
    significant first. ``start`` is cantools' ``Signal.start`` (the DBC start bit: the LSB for
    little endian, the MSB in the DBC's sawtooth numbering for big endian)."""
    if byte_order == "little_endian":
        return [start + length - 1 - i for i in range(length)]
    out, pos = [], start
    for _ in range(length):
        out.append(pos)
        pos = pos + 15 if pos % 8 == 0 else pos - 1
    return out


class MessageDecoder:
    """The vectorised decoder of one cantools message."""

    def __init__(self, message):
        if message.is_multiplexed():
            raise ValueError(f"message {message.name}: multiplexed messages are decoded by cantools frame by frame")
        self.message = message
        self.length = message.length
        self.fields = []
        for s in message.signals:
            pos = bit_positions(s.start, s.length, s.byte_order)
            if max(pos) >= 8 * self.length or min(pos) < 0:
                raise ValueError(f"message {message.name}: signal {s.name} lies outside its {self.length} bytes")
            self.fields.append((s, np.array(pos, dtype=np.intp),
                                np.array([1 << (s.length - 1 - i) for i in range(s.length)], dtype=np.uint64)))

    def _bits(self, payloads) -> np.ndarray:
        p = np.asarray(payloads, dtype=np.uint8)
        if p.ndim != 2 or p.shape[1] < self.length:
            raise ValueError(f"message {self.message.name}: payloads must be (n, >= {self.length}) bytes, "
                             f"got shape {p.shape}")
        return np.unpackbits(p[:, :self.length], axis=1, bitorder="little")

    def raw(self, payloads) -> dict:
        """{signal: raw values}: uint64 or int64 integers, float32/float64 for IEEE float signals."""
        bits = self._bits(payloads)
        out = {}
        for s, pos, w in self.fields:
            u = (bits[:, pos].astype(np.uint64) * w).sum(axis=1, dtype=np.uint64)
            if s.is_float:
                out[s.name] = u.astype(np.uint32).view(np.float32) if s.length == 32 else u.view(np.float64)
            elif s.is_signed:  # two's complement: shift the sign bit to bit 63, shift back arithmetically
                k = np.uint64(64 - s.length)
                out[s.name] = (u << k).view(np.int64) >> k.astype(np.int64)
            else:
                out[s.name] = u
        return out

    def values(self, payloads) -> dict:
        """{signal: cantools' decode(decode_choices=False) value}: integer arrays (int64, uint64 or
        object of Python ints) where cantools gives ints, float64 where it gives floats."""
        out = {}
        with np.errstate(invalid="ignore", over="ignore"):  # NaN/inf IEEE payloads: as Python computes
            for s, v in zip(self.message.signals, self.raw(payloads).values()):
                out[s.name] = _value(s, v)
        return out

    def decode(self, payloads) -> dict:
        """{signal: physical value raw * scale + offset} as float64: the float64 of cantools' value
        (ints rounded once to the nearest double)."""
        return {name: _as_float(v) for name, v in self.values(payloads).items()}


def _value(s, v):
    """Signal ``s``'s raw values ``v`` through its cantools conversion, evaluated as cantools does."""
    conv = getattr(s.conversion, "_conversion", None) or s.conversion  # choices: the numeric one
    scale, offset = conv.scale, conv.offset
    if isinstance(conv, IdentityConversion):
        return v.astype(np.float64) if s.is_float else v
    if isinstance(conv, LinearIntegerConversion):
        return _exact_linear(v, s.length, s.is_signed, int(scale), int(offset))
    if isinstance(scale, int) and not s.is_float:  # Python: the exact int raw * scale, rounded once, + offset
        return _as_float(_exact_linear(v, s.length, s.is_signed, scale, 0)) + float(offset)
    return v.astype(np.float64) * float(scale) + float(offset)


def _as_float(v):
    """float64 of each value, rounded once to nearest (Python ints in an object array too)."""
    if v.dtype == object:
        return np.array([float(i) for i in v.tolist()], dtype=np.float64)
    return v.astype(np.float64)


def _exact_linear(v, length, signed, scale: int, offset: int):
    """raw * scale + offset in exact integer arithmetic (as Python evaluates cantools' ints)."""
    lo = -(1 << (length - 1)) if signed else 0
    hi = (1 << (length - 1)) - 1 if signed else (1 << length) - 1
    ends = [lo * scale + offset, hi * scale + offset]
    lo, hi = min(ends), max(ends)
    if (-(1 << 63) <= lo and hi < 1 << 63) or (0 <= lo and hi < 1 << 64):  # 2^64-modular arithmetic is exact
        u = v.astype(np.uint64) * np.uint64(scale % (1 << 64)) + np.uint64(offset % (1 << 64))
        return u if lo >= 0 and hi >= 1 << 63 else u.view(np.int64)
    return np.array([int(i) * scale + offset for i in v.tolist()], dtype=object)


class FrameDecoder:
    """One frame's raw integer signal values with Python int arithmetic, for the live path:
    ``FrameDecoder(message).raw(data)`` equals cantools' ``decode(data, decode_choices=False,
    scaling=False)`` (every signal, unscaled, in the message's order). Messages with float or
    multiplexed signals are refused (ValueError): decode those with cantools."""

    def __init__(self, message):
        if message.is_multiplexed() or any(s.is_float for s in message.signals):
            raise ValueError(f"message {message.name}: float or multiplexed signals are decoded by cantools")
        self.length = message.length
        self.fields = []  # (name, big endian, shift, mask, sign bit or 0)
        for s in message.signals:
            mask, sign = (1 << s.length) - 1, (1 << (s.length - 1)) if s.is_signed else 0
            if s.byte_order == "little_endian":
                self.fields.append((s.name, False, s.start, mask, sign))
            else:
                msb = (self.length - 1 - s.start // 8) * 8 + s.start % 8
                self.fields.append((s.name, True, msb - s.length + 1, mask, sign))
        self.need_big = any(f[1] for f in self.fields)
        self.need_little = not all(f[1] for f in self.fields)

    def raw(self, data) -> dict:
        d = data[:self.length]
        le = int.from_bytes(d, "little") if self.need_little else 0
        be = int.from_bytes(d, "big") if self.need_big else 0
        out = {}
        for name, big, shift, mask, sign in self.fields:
            x = ((be if big else le) >> shift) & mask
            out[name] = x - (sign << 1) if sign and x & sign else x
        return out
