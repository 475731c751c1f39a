"""Decode every frame of one message at once: numpy bit-field extraction from the cantools
signal definitions (start bit, length, byte order, sign, IEEE float, scale, offset).

    dec = MessageDecoder(db.get_message_by_name("WMR_ENC_01"))
    raw = dec.raw(payloads)          # {signal: int64 / uint64 / float array}, like decode(scaling=False)
    phys = dec.decode(payloads)      # {signal: float64 array}, like decode(decode_choices=False)

``payloads`` is an (n, length) uint8 array (classic CAN or CAN FD). The result equals
cantools' own decode value for value (``tests/can/test_fastdecode.py`` checks every signal of
every DBC in the package and randomly generated layouts); multiplexed messages are refused
here (decode those with cantools frame by frame).
"""

from __future__ import annotations

import numpy as np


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

    def decode(self, payloads) -> dict:
        """{signal: physical value raw * scale + offset} as float64 (cantools' arithmetic)."""
        out = {}
        for s, v in zip(self.message.signals, self.raw(payloads).values()):
            x = v.astype(np.float64)
            if s.scale != 1 or s.offset != 0:
                x = x * float(s.scale) + float(s.offset)
            out[s.name] = x
        return out
