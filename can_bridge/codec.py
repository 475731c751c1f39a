"""Frame codec: DBC messages (cantools) with rolling counter and checksum.

``Codec`` packs and checks one message; ``EncoderFrames`` turns wheel counts
(and aux values) at a sensor time into the frames a mapping expects, the
inverse of what the bridge decodes. Protected messages carry a byte-aligned
checksum (``crc``) and a rolling counter that increments by one per frame.
"""

from __future__ import annotations

import can

from . import crc as _crc
from .mapping import BridgeMap, Protection


def own_protection(message) -> Protection:
    """Protection of a wmr.dbc message by its signal names (CRC, Counter, SensorTime)."""
    names = {s.name: s for s in message.signals}
    p = Protection()
    if "Counter" in names:
        p.counter, p.counter_bits = "Counter", names["Counter"].length
    if "CRC" in names:
        p.checksum, p.checksum_byte = "CRC", names["CRC"].start // 8
    if "SensorTime" in names:
        s = names["SensorTime"]
        p.timestamp, p.timestamp_bits, p.timestamp_scale = "SensorTime", s.length, float(s.scale)
    return p


class Codec:
    """Encode/check one DBC message; ``protection`` says where counter and checksum sit."""

    def __init__(self, message, protection: Protection | None = None):
        self.message = message
        self.p = own_protection(message) if protection is None else protection
        self.frame_id = message.frame_id
        self.is_extended_id = message.is_extended_frame
        self.length = message.length
        self._crc = _crc.for_message(message, self.p) if self.p.checksum else None
        self.counter = 0

    def checksum(self, data: bytes) -> int:
        """The checksum value ``data`` should carry (its checksum bytes are ignored)."""
        return self._crc.compute(data)

    def check_many(self, payloads):
        """bool per row of an (n, length) uint8 array: its checksum is right (all True unprotected)."""
        import numpy as np
        p = np.asarray(payloads, dtype=np.uint8)
        if self._crc is None:
            return np.ones(p.shape[0], dtype=bool)
        return self._crc.check_many(p)

    def pack(self, values: dict, *, scaling: bool = True, counter: int | None = None) -> bytes:
        """Payload for ``values`` (signals left out are 0); counter and checksum are filled in.

        counter: the rolling counter to send; None takes the codec's own, which
        then advances by one (mod 2^bits).
        """
        vals = {s.name: 0 for s in self.message.signals}
        vals.update(values)
        if self.p.counter:
            if counter is None:
                counter = self.counter
                self.counter = (self.counter + 1) % (1 << self.p.counter_bits)
            vals[self.p.counter] = counter if not scaling else counter * self.message.get_signal_by_name(
                self.p.counter).scale
        if self.p.checksum:
            vals[self.p.checksum] = 0
        data = bytearray(self.message.encode(vals, scaling=scaling, padding=False, strict=True))
        if self._crc:
            self._crc.write(data)
        return bytes(data)

    def frame(self, values: dict, timestamp: float = 0.0, **kw) -> can.Message:
        return can.Message(arbitration_id=self.frame_id, is_extended_id=self.is_extended_id,
                           data=self.pack(values, **kw), timestamp=timestamp)

    def check(self, data) -> str | None:
        """None if the payload is acceptable, else the reason ('length' or 'checksum')."""
        if len(data) != self.length:
            return "length"
        if self._crc and not self._crc.check(data):
            return "checksum"
        return None

    def unpack(self, data, scaling: bool = False) -> dict:
        return self.message.decode(bytes(data), decode_choices=False, scaling=scaling)


class EncoderFrames:
    """Frames carrying wheel counts (and aux values) as a mapping reads them.

    ``frames(counts, t, aux)`` returns one frame per input message: counts are
    reduced to each tick signal's width, t [s] is written to the timestamp
    signal (wrapping), aux values are mapped back through their mapping offset and scale.
    """

    def __init__(self, bmap: BridgeMap):
        self.map = bmap
        self.codecs = {m: Codec(bmap.message(m), bmap.protection[m]) for m in bmap.input_messages}
        self._by_msg = {m: ([], []) for m in bmap.input_messages}
        for i, w in enumerate(bmap.wheels):
            if w.kind != "ticks":
                raise ValueError(f"EncoderFrames writes tick counts; wheel {w.name!r} is a {w.kind} signal")
            if w.direction is not None or bmap.gyro is not None:
                raise ValueError(f"EncoderFrames writes signed tick counts and aux signals; the mapping's "
                                 f"wheel {w.name!r} has a direction signal or the mapping a [gyro]")
            sig = bmap.message(w.message).get_signal_by_name(w.signal)
            self._by_msg[w.message][0].append((i, w.signal, (1 << sig.length) - 1, sig.is_signed, sig.length))
        for a in bmap.aux:
            self._by_msg[a.message][1].append((a.name, a.signal, a.scale, a.offset))

    def frames(self, counts, t: float, aux: dict | None = None, timestamp: float | None = None):
        """Frames for one sample at sensor time t [s]; ``timestamp`` stamps the can.Message."""
        out = []
        for m, (wheels, auxs) in self._by_msg.items():
            c = self.codecs[m]
            raw = {}
            for i, sig, mask, signed, n in wheels:
                v = int(counts[i]) & mask
                if signed and v >= 1 << (n - 1):
                    v -= 1 << n
                raw[sig] = v
            if c.p.timestamp:
                raw[c.p.timestamp] = int(round(t / c.p.timestamp_scale)) % (1 << c.p.timestamp_bits)
            for name, sig, scale, offset in auxs:
                s = c.message.get_signal_by_name(sig)
                raw[sig] = int(round((((aux or {})[name] - offset) / scale - s.offset) / s.scale))
            out.append(can.Message(arbitration_id=c.frame_id, is_extended_id=c.is_extended_id,
                                   data=c.pack(raw, scaling=False),
                                   timestamp=t if timestamp is None else timestamp))
        return out
