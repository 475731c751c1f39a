"""The vectorised decoder equals cantools' decode for every signal of every DBC in the package
and of randomly generated layouts (Intel/Motorola, signed/unsigned, 1-64 bits, IEEE floats,
scale/offset, classic and FD lengths)."""

from __future__ import annotations

import math
import struct
from pathlib import Path

import cantools
import numpy as np
import pytest
from cantools.database.can import Message, Signal
from cantools.database.conversion import BaseConversion

import can_bridge
from can_bridge.fastdecode import MessageDecoder, bit_positions

DBCS = sorted(Path(can_bridge.__file__).parent.rglob("*.dbc"))


def same(a, b) -> bool:
    """Bit-for-bit equal floats (NaNs: both NaN), equal ints; an int never equals a float."""
    if isinstance(b, float):
        if not isinstance(a, float):
            return False
        return (math.isnan(a) and math.isnan(b)) or struct.pack("<d", a) == struct.pack("<d", b)
    return isinstance(a, int) and not isinstance(a, bool) and a == b


def pyval(x):
    """A numpy element as the Python number it stands for."""
    return x if isinstance(x, (int, float)) else x.item()


def check(msg, payloads):
    dec = MessageDecoder(msg)
    raw, vals, phys = dec.raw(payloads), dec.values(payloads), dec.decode(payloads)
    for i, p in enumerate(payloads):
        want_raw = msg.decode(bytes(p), decode_choices=False, scaling=False)
        want = msg.decode(bytes(p), decode_choices=False)
        named = msg.decode(bytes(p)) if any(s.choices for s in msg.signals) else {}
        for s in msg.signals:
            if s.choices:  # the documented way to get labels: raw values through signal.choices
                label = s.choices.get(int(raw[s.name][i]))
                assert (str(label) if label is not None else vals[s.name][i]) == \
                    (str(named[s.name]) if label is not None else named[s.name]), (msg.name, s.name, i)
            r = raw[s.name][i]
            if s.is_float:
                assert np.array_equal(np.float64(r), np.float64(want_raw[s.name]), equal_nan=True), (msg.name, s.name, i)
            else:
                assert int(r) == int(want_raw[s.name]), (msg.name, s.name, i, int(r), want_raw[s.name])
            w = want[s.name]
            assert same(pyval(vals[s.name][i]), w), (msg.name, s.name, s.conversion, i, vals[s.name][i], w)
            assert same(float(phys[s.name][i]), float(w)), (msg.name, s.name, s.conversion, i, phys[s.name][i], w)


@pytest.mark.parametrize("dbc", DBCS, ids=[p.name for p in DBCS])
def test_every_signal_of_the_shipped_dbcs(dbc):
    db = cantools.database.load_file(str(dbc))
    rng = np.random.default_rng(7)
    msgs = [m for m in db.messages if not m.is_multiplexed()]
    assert msgs
    for m in msgs:
        check(m, rng.integers(0, 256, size=(200, m.length), dtype=np.uint8))


def sawtooth(start, length, order):
    """Bits (byte * 8 + bit) a DBC signal occupies: Intel counts up from its LSB; Motorola runs
    from its MSB down each byte, then to bit 7 of the next byte (DBC sawtooth numbering)."""
    if order == "little_endian":
        return [start + i for i in range(length)]
    out, b = [], start
    for _ in range(length):
        out.append(b)
        b = b + 15 if b % 8 == 0 else b - 1
    return out


LENGTHS = [1, 2, 3, 4, 5, 6, 7, 8, 8, 8, 8, 12, 16, 20, 24, 32, 48, 64, 64]
FLOAT_SCALES = [0.01, 0.5, 1e-3, 0.0625, 0.1, 1 / 3, -0.25, 1e-5, 0.05]


def random_conversion(rng, n, is_float):
    """(scale, offset, choices) in each of cantools' conversion kinds."""
    kind = rng.integers(0, 6)
    choices = None
    if kind == 0 or (is_float and kind >= 4):
        scale, offset = 1, 0                                                     # identity
    elif kind == 1:
        scale, offset = float(rng.choice(FLOAT_SCALES)), float(np.round(rng.normal(0, 100), 3))
    elif kind == 2:
        scale, offset = int(rng.choice([2, 3, -1, 7, 1000, 10**6])), int(rng.integers(-10**6, 10**6))
    elif kind == 3:
        scale, offset = int(rng.choice([3, 5, -7])), float(rng.choice([0.5, -40.25, 1e-3]))
    elif kind == 4:
        scale, offset = float(rng.choice(FLOAT_SCALES)), int(rng.integers(-500, 500))
    else:
        scale, offset = (1, 0) if rng.random() < 0.5 else (float(rng.choice(FLOAT_SCALES)), 0)
        choices = {int(v): f"c{v}" for v in rng.integers(0, 1 << min(n, 8), 3)} if n <= 16 else None
    return scale, offset, choices


def random_message(rng, k):
    """A message built with cantools' own classes (strict: cantools checks overlaps and bounds)."""
    length = int(rng.choice(LENGTHS))
    free = set(range(8 * length))
    signals = []
    for j in range(int(rng.integers(1, 11))):
        order = "little_endian" if rng.random() < 0.5 else "big_endian"
        is_float = rng.random() < 0.12
        n = int(rng.choice([32, 64])) if is_float else int(rng.integers(1, 65))
        if rng.random() < 0.2:
            n = 64 if not is_float else n                                         # whole 64-bit fields
        for _ in range(60):
            start = int(rng.integers(0, 8 * length))
            pos = sawtooth(start, n, order)
            if min(pos) >= 0 and max(pos) < 8 * length and set(pos) <= free:
                break
        else:
            continue
        free -= set(pos)
        scale, offset, choices = random_conversion(rng, n, is_float)
        signals.append(Signal(f"s{j}", start, n, order, is_signed=bool(rng.random() < 0.5) and not is_float,
                              conversion=BaseConversion.factory(scale=scale, offset=offset, choices=choices,
                                                                is_float=is_float)))
    return Message(0x100 + k, f"M{k}", length, signals, is_fd=length > 8, strict=True)


def payloads(rng, length, n=40):
    p = rng.integers(0, 256, size=(n, length), dtype=np.uint8)
    p[0], p[1] = 0, 255                                    # every field at its extremes
    p[2:6] = rng.choice(np.array([0x00, 0x7F, 0x80, 0xFF], dtype=np.uint8), size=(4, length))
    return p


def test_random_layouts():
    rng = np.random.default_rng(20261216)
    n_signals, kinds, lengths = 0, set(), set()
    for k in range(400):
        try:
            m = random_message(rng, k)
        except Exception as e:  # a layout cantools itself refuses
            pytest.fail(f"generator made an invalid layout: {e}")
        n_signals += len(m.signals)
        for s in m.signals:
            kinds.add((type(s.conversion).__name__, s.byte_order, s.is_signed, s.is_float))
            lengths.add(s.length)
        check(m, payloads(rng, m.length))
    assert n_signals > 900
    assert lengths >= set(range(1, 65)), sorted(set(range(1, 65)) - lengths)
    names = {k[0] for k in kinds}
    assert names >= {"IdentityConversion", "LinearConversion", "LinearIntegerConversion", "NamedSignalConversion"}
    assert {(k[1], k[2]) for k in kinds} == {(o, sg) for o in ("little_endian", "big_endian") for sg in (False, True)}


def test_bit_positions_follow_the_dbc_numbering():
    """fastdecode's bit order (MSB first) against the sawtooth written here, every start and length."""
    for order in ("little_endian", "big_endian"):
        for start in range(64):
            for n in range(1, 65):
                want = sawtooth(start, n, order)
                if max(want) >= 64 or min(want) < 0:
                    continue
                got = bit_positions(start, n, order)
                assert got == (want[::-1] if order == "little_endian" else want), (order, start, n)


def test_exact_ints_where_cantools_gives_ints():
    """64-bit fields with integral scale: cantools' exact Python ints, not doubles."""
    sigs = [Signal("u", 0, 64, "little_endian", conversion=BaseConversion.factory(scale=3, offset=-5)),
            Signal("i", 64, 64, "little_endian", is_signed=True, conversion=BaseConversion.factory(scale=1, offset=0)),
            Signal("f", 135, 64, "big_endian", conversion=BaseConversion.factory(scale=3, offset=0.5))]
    m = Message(0x200, "BIG", 24, sigs, is_fd=True, strict=True)
    p = np.full((1, 24), 0xFF, dtype=np.uint8)
    p[0, 15] = 0x80                                        # i = 0x80FF..FF: negative in 64 bits
    v = MessageDecoder(m).values(p)
    want = m.decode(bytes(p[0]), decode_choices=False)
    assert int(v["u"][0]) == want["u"] == 3 * (2**64 - 1) - 5 and v["u"].dtype == object
    assert int(v["i"][0]) == want["i"] and v["i"].dtype == np.int64
    assert float(v["f"][0]) == want["f"] == float(3 * (2**64 - 1)) + 0.5


def test_bad_input_is_refused_with_the_message_name():
    db = cantools.database.load_file(str(DBCS[0]))
    m = next(m for m in db.messages if not m.is_multiplexed())
    with pytest.raises(ValueError, match=f"message {m.name}: payloads must be"):
        MessageDecoder(m).raw(np.zeros((3, m.length - 1), dtype=np.uint8))
