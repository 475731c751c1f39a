"""Checksum table, user parameter sets, plug-ins and the timestamp unit override, against the
published check values (reveng CRC catalogue / AUTOSAR SWS CRC Library), crccheck (an
independent implementation installed with cantools), a bitwise reference written here from the
polynomial definition, and frames packed by cantools."""

from __future__ import annotations

import functools
import math
import sys
import textwrap

import can
import cantools
import numpy as np
import pytest
from crccheck import crc as cc

from can_bridge import crc, mapping
from can_bridge.bridge import OdometryBridge
from can_bridge.codec import Codec

# catalogue check values over b"123456789" (typed from the catalogue, not read from can_bridge)
PUBLISHED = {"crc8_sae_j1850": 0x4B, "crc8_autosar": 0xDF, "crc8h2f_e2e_p2": 0xDF, "crc8_maxim": 0xA1,
             "crc16_ccitt_false": 0x29B1, "crc16_arc": 0xBB3D, "sum8": 0xDD, "sum16": 0x01DD, "xor8": 0x31}
CRCCHECK = {"crc8_sae_j1850": cc.Crc8SaeJ1850, "crc8_autosar": cc.Crc8Autosar, "crc8h2f_e2e_p2": cc.Crc8Autosar,
            "crc8_maxim": cc.Crc8Maxim, "crc16_ccitt_false": cc.Crc16CcittFalse, "crc16_arc": cc.Crc16Arc}
PARAMS = {"crc8_sae_j1850": (8, 0x1D, 0xFF, False, False, 0xFF), "crc8_autosar": (8, 0x2F, 0xFF, False, False, 0xFF),
          "crc8h2f_e2e_p2": (8, 0x2F, 0xFF, False, False, 0xFF), "crc8_maxim": (8, 0x31, 0, True, True, 0),
          "crc16_ccitt_false": (16, 0x1021, 0xFFFF, False, False, 0), "crc16_arc": (16, 0x8005, 0, True, True, 0)}


def crc_bitwise(data: bytes, width, poly, init, refin, refout, xorout) -> int:
    """The Rocksoft-model CRC one bit at a time: polynomial long division of the message."""
    top, mask, reg = 1 << (width - 1), (1 << width) - 1, init
    for b in data:
        if refin:
            b = int(f"{b:08b}"[::-1], 2)
        for i in range(7, -1, -1):
            bit = ((b >> i) & 1) ^ (1 if reg & top else 0)
            reg = (reg << 1) & mask
            if bit:
                reg ^= poly
    if refout:
        reg = int(f"{reg:0{width}b}"[::-1], 2)
    return reg ^ xorout


def rand_bytes(rng, n):
    return bytes(rng.integers(0, 256, n).tolist())


@pytest.mark.parametrize("name", sorted(PUBLISHED))
def test_published_check_values(name):
    assert crc.ALGORITHMS[name](b"123456789") == PUBLISHED[name]
    if name in PARAMS:
        assert crc_bitwise(b"123456789", *PARAMS[name]) == PUBLISHED[name]


@pytest.mark.parametrize("name", sorted(CRCCHECK))
def test_crcs_equal_crccheck_and_the_bitwise_reference(name):
    alg, ref = crc.ALGORITHMS[name], CRCCHECK[name]
    rng = np.random.default_rng(hash(name) % 2**32)
    for _ in range(300):
        d = rand_bytes(rng, rng.integers(0, 65))
        assert alg(d) == ref.calc(d) == crc_bitwise(d, *PARAMS[name]), d.hex()


def test_sum_and_xor_equal_their_definition():
    rng = np.random.default_rng(5)
    for _ in range(200):
        d = rand_bytes(rng, rng.integers(0, 65))
        assert crc.ALGORITHMS["sum8"](d) == sum(d) % 256
        assert crc.ALGORITHMS["sum16"](d) == sum(d) % 65536
        assert crc.ALGORITHMS["xor8"](d) == functools.reduce(lambda a, b: a ^ b, d, 0)


@pytest.mark.parametrize("name", sorted(crc.ALGORITHMS))
def test_vectorised_algorithm_equals_the_per_frame_one(name):
    alg = crc.ALGORITHMS[name]
    rng = np.random.default_rng(11)
    for k in (0, 1, 7, 63):
        cols = rng.integers(0, 256, (400, k), dtype=np.uint8)
        got = alg.many(cols)
        assert got.tolist() == [alg(bytes(r)) for r in cols]


@pytest.mark.parametrize("spec,ref", [
    (dict(width=8, poly=0x1D, init=0xFF, xorout=0xFF, refin=False, refout=False, check=0x4B), cc.Crc8SaeJ1850),
    (dict(width=16, poly=0x1021, refin=True, refout=True, check=0x2189), cc.Crc16Kermit),
    (dict(width=16, poly=0x1021, init=0x1D0F, check=0xE5CC), cc.Crc16AugCcitt),
    (dict(width=8, poly=0x07, check=0xF4), cc.Crc8),
    (dict(width=16, poly=0x8005, init=0xFFFF, refin=True, refout=True, xorout=0xFFFF, check=0xB4C8), cc.Crc16Usb),
])
def test_user_parameter_sets_equal_crccheck(spec, ref):
    alg = crc.algorithm(spec)
    rng = np.random.default_rng(2)
    for _ in range(100):
        d = rand_bytes(rng, rng.integers(0, 20))
        assert alg(d) == ref.calc(d)
    cols = rng.integers(0, 256, (100, 9), dtype=np.uint8)
    assert alg.many(cols).tolist() == [ref.calc(bytes(r)) for r in cols]


def test_user_parameter_set_with_a_wrong_check_value_is_refused():
    with pytest.raises(ValueError, match=r"gives 0x4b over b'123456789', its check = 75\b|gives 0x4b"):
        crc.algorithm(dict(width=8, poly=0x1D, init=0xFF, xorout=0xFF, check=0x4C))


# ---------------------------------------------------------------- messages
DBC = textwrap.dedent("""\
    VERSION ""
    NS_ :
    BS_:
    BU_: ECU
    BO_ 291 WHEELS: 8 ECU
     SG_ TickL : 7|16@0+ (1,0) [0|65535] "" ECU
     SG_ TickR : 23|16@0+ (1,0) [0|65535] "" ECU
     SG_ Time : 39|16@0+ (1,0) [0|65535] "s" ECU
     SG_ Alive : 51|4@0+ (1,0) [0|15] "" ECU
     SG_ Chk : 63|8@0+ (1,0) [0|255] "" ECU
    BO_ 292 INTEL16: 8 ECU
     SG_ A : 0|16@1+ (1,0) [0|65535] "" ECU
     SG_ Alive : 16|4@1+ (1,0) [0|15] "" ECU
     SG_ B : 24|16@1- (1,0) [0|0] "" ECU
     SG_ Chk16 : 48|16@1+ (1,0) [0|65535] "" ECU
    BO_ 293 MOTO16: 8 ECU
     SG_ Chk16 : 7|16@0+ (1,0) [0|65535] "" ECU
     SG_ A : 23|16@0+ (1,0) [0|65535] "" ECU
     SG_ Alive : 35|4@0+ (1,0) [0|15] "" ECU
    BO_ 294 E2E_P2: 8 ECU
     SG_ CRC : 0|8@1+ (1,0) [0|255] "" ECU
     SG_ Counter : 8|4@1+ (1,0) [0|15] "" ECU
     SG_ Speed : 16|16@1+ (0.01,0) [0|655.35] "km/h" ECU
     SG_ Time : 32|16@1+ (1,0) [0|65535] "ms" ECU
    BA_DEF_ BO_ "GenMsgCycleTime" INT 0 65535;
    BA_DEF_DEF_ "GenMsgCycleTime" 0;
    BA_ "GenMsgCycleTime" BO_ 291 20;
    BA_ "GenMsgCycleTime" BO_ 294 20;
    """)
DATA_IDS = [0x0F, 0x21, 0x3A, 0x44, 0x5B, 0x67, 0x72, 0x8D, 0x96, 0xA9, 0xB1, 0xC4, 0xD8, 0xE3, 0xF0, 0x07]


@pytest.fixture(scope="module")
def db():
    return cantools.database.load_string(DBC, "dbc")


def prot(**kw):
    return mapping.Protection(**kw)


def raw_frames(msg, rng, n=200):
    """Random signal values packed by cantools (checksum field left 0)."""
    out = []
    for _ in range(n):
        vals = {}
        for s in msg.signals:
            lo, hi = (-(1 << (s.length - 1)), (1 << (s.length - 1)) - 1) if s.is_signed else (0, (1 << s.length) - 1)
            vals[s.name] = int(rng.integers(lo, hi + 1))
        out.append(vals)
    return out


CASES = {  # message, protection, independent reference: payload -> checksum value
    "motorola 8 bit at 63|8@0+, SAE-J1850 + id": (
        "WHEELS", dict(checksum="Chk", counter="Alive", checksum_algorithm="crc8_sae_j1850"),
        lambda d: cc.Crc8SaeJ1850.calc(bytes(d[:7]) + (291).to_bytes(2, "little"))),
    "intel 16 bit, CCITT-FALSE, no id": (
        "INTEL16", dict(checksum="Chk16", checksum_algorithm="crc16_ccitt_false", data_id=False),
        lambda d: cc.Crc16CcittFalse.calc(bytes(d[:6]))),
    "motorola 16 bit, ARC, fixed data id first": (
        "MOTO16", dict(checksum="Chk16", checksum_algorithm="crc16_arc", data_id=0xBEEF, data_id_position="start"),
        lambda d: cc.Crc16Arc.calc(b"\xef\xbe" + bytes(d[2:]))),
    "E2E profile 2": (
        "E2E_P2", dict(checksum="CRC", counter="Counter", checksum_algorithm="crc8h2f_e2e_p2", data_id=DATA_IDS),
        lambda d: cc.Crc8Autosar.calc(bytes(d[1:]) + bytes([DATA_IDS[d[1] & 0x0F]]))),
    "byte sum over chosen bytes": (
        "WHEELS", dict(checksum="Chk", checksum_algorithm="sum8", data_id=False, checksum_covers=(0, 1, 2, 3, 6)),
        lambda d: (d[0] + d[1] + d[2] + d[3] + d[6]) % 256),
    "xor with the id": (
        "WHEELS", dict(checksum="Chk", checksum_algorithm="xor8"),
        lambda d: functools.reduce(lambda a, b: a ^ b, bytes(d[:7]) + (291).to_bytes(2, "little"), 0)),
}


@pytest.mark.parametrize("case", list(CASES))
def test_checksum_on_frames_equals_an_independent_computation(db, case):
    name, kw, ref = CASES[case]
    msg = db.get_message_by_name(name)
    kw = dict(kw)
    if kw.get("counter"):
        kw["counter_bits"] = msg.get_signal_by_name(kw["counter"]).length
    codec = Codec(msg, prot(**kw))
    sig = msg.get_signal_by_name(kw["checksum"])
    rng = np.random.default_rng(len(case))
    good = []
    for vals in raw_frames(msg, rng):
        d = codec.pack(vals, scaling=False, counter=vals.get(kw.get("counter")))
        assert msg.decode(d, decode_choices=False, scaling=False)[sig.name] == ref(d), case  # cantools reads it
        assert codec.check(d) is None
        good.append(d)
    payloads = np.frombuffer(b"".join(good), dtype=np.uint8).reshape(len(good), msg.length).copy()
    flips = rng.integers(0, 8 * msg.length, len(good))
    bad = payloads.copy()
    bad[np.arange(len(good)), flips // 8] ^= (1 << (flips % 8)).astype(np.uint8)
    mixed = np.where(rng.random(len(good))[:, None] < 0.5, bad, payloads)
    want = np.array([codec.check(bytes(r)) is None for r in mixed])
    assert want.sum() not in (0, len(good))
    np.testing.assert_array_equal(codec.check_many(mixed), want)
    np.testing.assert_array_equal(crc.check_many(mixed, codec._crc), want)
    # a single flipped bit is caught by every CRC; a sum/xor misses flips in uncovered bytes only
    if "sum" not in case:
        assert not codec.check_many(bad).any()


def test_e2e_profile2_equals_the_autosar_e2e_package(db):
    """The CRC byte of E2E Profile 2 as the autosar-e2e package (C, from the AUTOSAR spec) writes it."""
    e2e_p02 = pytest.importorskip("e2e.p02")
    msg = db.get_message_by_name("E2E_P2")
    codec = Codec(msg, prot(checksum="CRC", counter="Counter", counter_bits=4, checksum_algorithm="crc8h2f_e2e_p2",
                            data_id=DATA_IDS))
    rng = np.random.default_rng(9)
    frames = []
    for k in range(64):
        d = bytearray(rand_bytes(rng, 8))
        d[1] = (d[1] & 0xF0) | (k % 16)
        e2e_p02.e2e_p02_protect(d, bytes(DATA_IDS), increment_counter=False)
        assert codec.checksum(bytes(d)) == d[0] and codec.check(bytes(d)) is None, k
        frames.append(bytes(d))
    pay = np.frombuffer(b"".join(frames), dtype=np.uint8).reshape(-1, 8)
    assert codec.check_many(pay).all()
    pay = pay.copy()
    pay[:, 1] ^= 0x01  # another counter value selects another data id: every CRC fails
    assert not codec.check_many(pay).any()


@pytest.mark.parametrize("name", sorted(PARAMS))
def test_crcs_equal_crcmod(name):
    crcmod = pytest.importorskip("crcmod")
    width, poly, init, refin, refout, xorout = PARAMS[name]
    assert refin == refout  # crcmod's model has one 'rev' flag
    # crcmod takes the poly with its x^width term and initCrc = init ^ xorout (its documented convention)
    f = crcmod.mkCrcFun((1 << width) | poly, initCrc=init ^ xorout, rev=refin, xorOut=xorout)
    rng = np.random.default_rng(4)
    for _ in range(200):
        d = rand_bytes(rng, rng.integers(0, 40))
        assert crc.ALGORITHMS[name](d) == f(d)


# ---------------------------------------------------------------- plug-ins
PLUGIN = textwrap.dedent("""\
    def toyota(data, *, arbitration_id, counter):
        return (sum(data) + (arbitration_id >> 8) + (arbitration_id & 0xFF) + len(data)) & 0xFF

    def needs_counter(data, *, arbitration_id, counter):
        return (counter * 17 + data[0]) & 0xFF

    def positional(data, arbitration_id):
        return 0

    def too_big(data, *, arbitration_id, counter):
        return 300

    def flaky(data, *, arbitration_id, counter):
        if data[0] == 0xEE:
            raise KeyError("no table entry")
        return sum(data) & 0xFF

    NOT_CALLABLE = 5
    """)


@pytest.fixture
def plugins(tmp_path, monkeypatch):
    (tmp_path / "oem_sums_crc15.py").write_text(PLUGIN)
    monkeypatch.syspath_prepend(str(tmp_path))
    yield "oem_sums_crc15"
    sys.modules.pop("oem_sums_crc15", None)


def write_map(tmp_path, message_table: str, dbc=DBC, drive_bits=16):
    (tmp_path / "car.dbc").write_text(dbc)
    p = tmp_path / "car.toml"
    p.write_text(textwrap.dedent(f"""\
        dbc = "car.dbc"
        [drive]
        odometry = "DiffDriveOdometry"
        params = {{ r = 0.05, L = 0.3, cpr = 1000, bits = {drive_bits} }}
        [[wheel]]
        name = "L"
        message = "WHEELS"
        signal = "TickL"
        [[wheel]]
        name = "R"
        message = "WHEELS"
        signal = "TickR"
        [message.WHEELS]
        """) + textwrap.dedent(message_table))
    return p


def wheel_frames(db, n, check, *, t_raw_per_frame=20, start=0):
    """Frames of WHEELS: ticks, Time in raw ms, Alive counter, checksum from ``check(data)``."""
    msg = db.get_message_by_name("WHEELS")
    frames = []
    for i in range(n):
        d = bytearray(msg.encode({"TickL": (start + 30 * i) % 65536, "TickR": (start + 31 * i) % 65536,
                                  "Time": (t_raw_per_frame * i) % 65536, "Alive": i % 16, "Chk": 0}))
        d[7] = check(d)
        frames.append(can.Message(arbitration_id=msg.frame_id, is_extended_id=False, data=bytes(d),
                                  timestamp=0.02 * i))
    return frames


def test_plugin_checksum_checks_frames(tmp_path, plugins, db):
    p = write_map(tmp_path, f"""\
        counter = "Alive"
        checksum = "Chk"
        checksum_algorithm = "{plugins}:toyota"
        timestamp = "Time"
        timestamp_unit = "ms"
        """)
    bm = mapping.load(p)

    def toyota(d):  # the payload with the checksum byte zeroed, as the plug-in contract says
        z = bytes(d[:7]) + b"\0"
        return (sum(z) + 0x01 + 0x23 + 8) & 0xFF
    frames = wheel_frames(db, 50, toyota)
    frames[17] = can.Message(arbitration_id=291, is_extended_id=False, timestamp=frames[17].timestamp,
                             data=bytes(frames[17].data[:7]) + bytes([frames[17].data[7] ^ 1]))
    b = OdometryBridge(bm)
    for f in frames:
        b.on_message_received(f)
    assert b.counters.bad_checksum == 1 and b.counters.accepted == 49
    codec = Codec(bm.message("WHEELS"), bm.protection["WHEELS"])
    pay = np.array([list(f.data) for f in frames], dtype=np.uint8)
    assert codec.check_many(pay).tolist() == [i != 17 for i in range(50)]


def test_a_plugin_that_raises_rejects_the_frame_loudly(tmp_path, plugins, db):
    bm = mapping.load(write_map(tmp_path, f'checksum = "Chk"\nchecksum_algorithm = "{plugins}:flaky"\n'))
    frames = wheel_frames(db, 10, lambda d: sum(bytes(d[:7])) & 0xFF)
    bad = bytearray(frames[4].data)
    bad[0] = 0xEE
    frames[4] = can.Message(arbitration_id=291, is_extended_id=False, data=bytes(bad), timestamp=frames[4].timestamp)
    b = OdometryBridge(bm)
    with pytest.warns(RuntimeWarning, match=r"plug-in 'oem_sums_crc15:flaky' failed on WHEELS frame ee.*KeyError"):
        for f in frames:
            b.on_message_received(f)
    assert b.counters.bad_checksum == 1 and b.counters.accepted == 9


@pytest.mark.parametrize("key", ["checksum_bytes = [0, 1]", "data_id = false", 'data_id_position = "start"'])
def test_keys_a_plugin_ignores_are_refused(tmp_path, plugins, key):
    p = write_map(tmp_path, f'checksum = "Chk"\nchecksum_algorithm = "{plugins}:toyota"\n{key}\n')
    name = key.split(" =")[0]
    with pytest.raises(ValueError, match=rf"\[message.WHEELS\] {name} does not apply to the plug-in "):
        mapping.load(p)


@pytest.mark.parametrize("target,match", [
    ("no_such_module_crc15:f", r"module 'no_such_module_crc15' does not import: ModuleNotFoundError"),
    ("{m}:missing", r"oem_sums_crc15 has no callable 'missing'"),
    ("{m}:NOT_CALLABLE", r"has no callable 'NOT_CALLABLE'"),
    ("{m}:positional", r"must take \(data, \*, arbitration_id, counter\)"),
    ("{m}:too_big", r"must return an int 0..255, got 300"),
    ("{m}:", r"must be 'package.module:function'"),
])
def test_bad_plugin_is_refused_naming_file_table_and_key(tmp_path, plugins, target, match):
    p = write_map(tmp_path, f"""\
        counter = "Alive"
        checksum = "Chk"
        checksum_algorithm = "{target.format(m=plugins)}"
        """)
    with pytest.raises(ValueError, match=match) as e:
        mapping.load(p)
    text = str(e.value)
    assert "\n" not in text and str(p) in text and "[message.WHEELS] checksum_algorithm" in text, text


# ---------------------------------------------------------------- mapping keys
BAD = {
    "table width": ('checksum_algorithm = { width = 12, poly = 0x1D }', r"checksum algorithm width must be 8 or 16"),
    "table even poly": ('checksum_algorithm = { width = 8, poly = 0x1C }', r"poly must be odd"),
    "table poly range": ('checksum_algorithm = { width = 8, poly = 0x11D }', r"poly must be an integer 0..0xff"),
    "table unknown key": ('checksum_algorithm = { width = 8, poly = 0x1D, reflect = true }', r"unknown key 'reflect'"),
    "table no poly": ('checksum_algorithm = { width = 8 }', r"needs poly"),
    "table refin type": ('checksum_algorithm = { width = 8, poly = 0x1D, refin = 1 }', r"refin must be true or false"),
    "table check": ('checksum_algorithm = { width = 8, poly = 0x1D, init = 0xFF, xorout = 0xFF, check = 0x4C }',
                    r"gives 0x4b over b'123456789'"),
    "table kind": ('checksum_algorithm = { width = 8, kind = "md5" }', r"kind must be crc, sum or xor"),
    "unknown name": ('checksum_algorithm = "crc8_sae"', r"must be one of crc8_sae_j1850, .*got 'crc8_sae'"),
    "algorithm type": ("checksum_algorithm = 5", r"checksum_algorithm must be a name, a parameter table"),
    "width mismatch": ('checksum_algorithm = "crc16_ccitt_false"', r"crc16_ccitt_false is 16 bits wide, the signal 'Chk' 8"),
    "e2e needs list": ('checksum_algorithm = "crc8h2f_e2e_p2"', r"crc8h2f_e2e_p2 needs data_id = \[\.\.\.\]"),
    "data id list length": ("data_id = [1, 2, 3]", r"data_id list must hold 16 bytes 0..255 .*'Alive'"),
    "data id list value": ("data_id = " + str([256] * 16), r"data_id list must hold 16 bytes"),
    "data id range": ("data_id = 70000", r"data_id must be true, false, a data id 0..65535"),
    "data id position": ('data_id_position = "middle"', r"data_id_position must be 'start' or 'end', got 'middle'"),
    "covers own byte": ("checksum_bytes = [0, 7]", r"checksum_bytes must list payload bytes 0..7 other than the "
                                                   r"checksum's own \[7\], got \[0, 7\]"),
    "covers range": ("checksum_bytes = [0, 9]", r"checksum_bytes must list payload bytes 0..7"),
    "covers empty": ("checksum_bytes = []", r"checksum_bytes must be a non-empty array"),
    "covers type": ('checksum_bytes = "0-6"', r"checksum_bytes must be a non-empty array"),
    "timestamp scale": ("timestamp_scale = -0.001", r"timestamp_scale \[s per raw tick\] must be > 0"),
    "timestamp scale type": ('timestamp_scale = "1ms"', r"timestamp_scale \[s per raw tick\] must be a finite number"),
    "timestamp unit": ('timestamp_unit = "min"', r"timestamp_unit must be one of s, ms, us, got 'min'"),
    "timestamp both": ('timestamp_unit = "ms"\ntimestamp_scale = 0.001', r"give timestamp_scale .* not both"),
}


@pytest.mark.parametrize("case", list(BAD))
def test_bad_protection_key_names_file_table_and_key(tmp_path, case):
    line, match = BAD[case]
    p = write_map(tmp_path, f'counter = "Alive"\nchecksum = "Chk"\ntimestamp = "Time"\n{line}\n')
    with pytest.raises(ValueError, match=match) as e:
        mapping.load(p)
    text = str(e.value)
    key = line.split("=")[0].strip().split("\n")[0]
    assert "\n" not in text and text.startswith(f"mapping file {p}: [message.WHEELS]"), text
    assert key in text, text


@pytest.mark.parametrize("line,key", [("data_id = false", "data_id"), ('checksum_algorithm = "sum8"', "checksum_algorithm"),
                                      ("checksum_bytes = [0]", "checksum_bytes"),
                                      ('timestamp_unit = "ms"', "timestamp_unit"),
                                      ("timestamp_scale = 0.001", "timestamp_scale")])
def test_a_key_without_its_signal_is_refused(tmp_path, line, key):
    p = write_map(tmp_path, f"{line}\n")
    signal = "timestamp" if key.startswith("timestamp") else "checksum"
    with pytest.raises(ValueError, match=rf"\[message.WHEELS\] {key} needs {signal} = "):
        mapping.load(p)


# ---------------------------------------------------------------- timestamp unit
@pytest.mark.parametrize("table,scale", [
    ("", 1.0),                              # the DBC says "s": 1 s per tick
    ('timestamp_unit = "ms"\n', 1e-3),      # the DBC's value is in ms
    ("timestamp_scale = 0.001\n", 1e-3),    # s per raw tick, whatever the DBC says
    ('timestamp_unit = "us"\n', 1e-6),
])
def test_timestamp_unit_override_sets_the_sensor_clock(tmp_path, db, table, scale):
    p = write_map(tmp_path, 'counter = "Alive"\nchecksum = "Chk"\ntimestamp = "Time"\n' + table)
    bm = mapping.load(p)
    assert bm.protection["WHEELS"].timestamp_scale == scale
    frames = wheel_frames(db, 40, lambda d: cc.Crc8SaeJ1850.calc(bytes(d[:7]) + (291).to_bytes(2, "little")))
    b = OdometryBridge(bm, keep_poses=True)
    for f in frames:
        b.on_message_received(f)
    if scale == 1e-3:  # 20 raw ms per 20 ms frame: every frame is a sample at its true time
        assert b.counters.accepted == 40 and b.counters.implausible == 0
        t = np.array([q[0] for q in b.poses])
        np.testing.assert_allclose(t, 0.02 * np.arange(40), rtol=0, atol=1e-12)
        assert math.isclose(b.last_sample_time, 0.78, abs_tol=1e-12)
    else:  # read as 20 s (or 20 us) per frame, the gate refuses the steps (time step / wheel speed)
        assert b.counters.implausible > 20 and b.counters.accepted < 20, b.counters


def test_dbc_unit_ms_is_honoured_and_override_takes_precedence(db):
    msg = db.get_message_by_name("E2E_P2")
    base = {"counter": "Counter", "checksum": "CRC", "checksum_algorithm": "crc8h2f_e2e_p2",
            "data_id": DATA_IDS, "timestamp": "Time"}
    assert mapping._protection("m", msg, base).timestamp_scale == 1e-3           # DBC unit "ms"
    assert mapping._protection("m", msg, {**base, "timestamp_unit": "us"}).timestamp_scale == 1e-6
    assert mapping._protection("m", msg, {**base, "timestamp_scale": 0.01}).timestamp_scale == 0.01


@pytest.mark.parametrize("line,match", [
    ('timestamp_unit = "min"', r"\[message.WHEELS\] timestamp_unit must be one of s, ms, us, got 'min'"),
    ('checksum_algorithm = "no_such_module_crc15:f"', r"\[message.WHEELS\] checksum_algorithm = .*does not import"),
    ("data_id = [1, 2]", r"\[message.WHEELS\] data_id list must hold 16 bytes"),
])
def test_cli_exits_2_with_one_line_naming_the_key(tmp_path, capsys, line, match):
    from wmr_fmu.apps import canbridge as cli
    m = write_map(tmp_path, f'counter = "Alive"\nchecksum = "Chk"\ntimestamp = "Time"\n{line}\n')
    log = tmp_path / "one.log"
    with can.Logger(str(log)) as w:
        w.on_message_received(can.Message(arbitration_id=291, data=bytes(8), is_extended_id=False, channel=0))
    with pytest.raises(SystemExit) as e:
        cli.main(["replay", str(log), "--map", str(m)])
    assert e.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert "Traceback" not in "\n".join(err), err   # argparse's usage lines, then the one error line
    assert err[-1].startswith("can-bridge replay: error: mapping file") and str(m) in err[-1]
    assert __import__("re").search(match, err[-1]), err[-1]
