"""The vectorised decoder equals cantools' decode for every signal of every DBC in the package
and of randomly generated layouts (Intel/Motorola, signed/unsigned, 1-64 bits, IEEE floats,
scale/offset, classic and FD lengths)."""

from __future__ import annotations

from pathlib import Path

import cantools
import numpy as np
import pytest
from cantools.database.can import Message, Signal
from cantools.database.conversion import BaseConversion

import can_bridge
from can_bridge.fastdecode import MessageDecoder, bit_positions

DBCS = sorted(Path(can_bridge.__file__).parent.rglob("*.dbc"))


def check(msg, payloads):
    dec = MessageDecoder(msg)
    raw, phys = dec.raw(payloads), dec.decode(payloads)
    for i, p in enumerate(payloads):
        want_raw = msg.decode(bytes(p), decode_choices=False, scaling=False)
        want = msg.decode(bytes(p), decode_choices=False)
        for s in msg.signals:
            r = raw[s.name][i]
            if s.is_float:
                assert np.array_equal(np.float64(r), np.float64(want_raw[s.name]), equal_nan=True), (msg.name, s.name, i)
            else:
                assert int(r) == int(want_raw[s.name]), (msg.name, s.name, i, int(r), want_raw[s.name])
            assert np.array_equal(phys[s.name][i], np.float64(want[s.name]), equal_nan=True), (msg.name, s.name, i)


@pytest.mark.parametrize("dbc", DBCS, ids=[p.name for p in DBCS])
def test_every_signal_of_the_shipped_dbcs(dbc):
    db = cantools.database.load_file(str(dbc))
    rng = np.random.default_rng(7)
    msgs = [m for m in db.messages if not m.is_multiplexed()]
    assert msgs
    for m in msgs:
        check(m, rng.integers(0, 256, size=(200, m.length), dtype=np.uint8))


def random_message(rng, k):
    length = int(rng.choice([8, 8, 16, 64]))
    free = set(range(8 * length))
    signals = []
    for j in range(int(rng.integers(1, 9))):
        order = "little_endian" if rng.random() < 0.5 else "big_endian"
        is_float = rng.random() < 0.15
        n = int(rng.choice([32, 64])) if is_float else int(rng.integers(1, 65))
        for _ in range(50):
            start = int(rng.integers(0, 8 * length))
            try:
                pos = bit_positions(start, n, order)
            except Exception:
                continue
            if min(pos) >= 0 and max(pos) < 8 * length and set(pos) <= free:
                break
        else:
            continue
        free -= set(pos)
        scale, offset = (1, 0) if rng.random() < 0.3 else (float(rng.choice([0.01, 0.5, 2.0, 1e-3, 0.0625])),
                                                             float(np.round(rng.normal(0, 100), 3)))
        signals.append(Signal(f"s{j}", start, n, order, is_signed=bool(rng.random() < 0.5) and not is_float,
                              conversion=BaseConversion.factory(scale=scale, offset=offset, is_float=is_float)))
    return Message(0x100 + k, f"M{k}", length, signals, is_fd=length > 8, strict=True)


def test_random_layouts():
    rng = np.random.default_rng(20261216)
    n_signals = 0
    for k in range(60):
        try:
            m = random_message(rng, k)
        except Exception as e:  # a layout cantools itself refuses
            pytest.fail(f"generator made an invalid layout: {e}")
        n_signals += len(m.signals)
        check(m, rng.integers(0, 256, size=(50, m.length), dtype=np.uint8))
    assert n_signals > 150


def test_bad_input_is_refused_with_the_message_name():
    db = cantools.database.load_file(str(DBCS[0]))
    m = next(m for m in db.messages if not m.is_multiplexed())
    with pytest.raises(ValueError, match=f"message {m.name}: payloads must be"):
        MessageDecoder(m).raw(np.zeros((3, m.length - 1), dtype=np.uint8))
