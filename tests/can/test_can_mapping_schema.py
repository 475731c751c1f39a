"""Mapping files are checked with a schema: every malformed mapping of issue 13 ends in exit 2 and
one line naming the key (through the CLI, so no traceback can leak), never a wrong meaning."""

import can
import pytest

from can_bridge import mapping
from wmr_fmu.apps import canbridge as cli

BASE = mapping.builtin("diffdrive").read_text().replace('dbc = "../dbc/wmr.dbc"',
                                                        f'dbc = "{mapping.DEFAULT_DBC}"')
SPEEDS = (mapping.MAPS / "example_car_speeds.toml").read_text().replace(
    'dbc = "example_car.dbc"', f'dbc = "{mapping.MAPS / "example_car.dbc"}"')
WHEEL_L = '[[wheel]]\nname = "L"\nmessage = "WMR_ENC_01"\nsignal = "Ticks0"\n'
WHEEL_R = '[[wheel]]\nname = "R"\nmessage = "WMR_ENC_01"\nsignal = "Ticks1"\n'


def edit(old, new, text=BASE):
    assert old in text
    return text.replace(old, new)


CASES = {
    "data_id string": (edit("data_id = true", 'data_id = "false"'), r"data_id must be true, false, a data id 0..65535 or a list of data-id bytes indexed by the counter, got str 'false'"),
    "output is input": (edit('pose = "WMR_ODOM_POSE"', 'pose = "WMR_ENC_01"'),
                        r"\[output\] pose = 'WMR_ENC_01' is an input message"),
    "cpr fraction": (edit("cpr = 4096,", "cpr = 4096.5,"), r"drive.params.cpr must be an integer, got float 4096.5"),
    "two wheels one signal": (edit(WHEEL_R, WHEEL_R.replace("Ticks1", "Ticks0")),
                              r"'R' and 'L' both read WMR_ENC_01.Ticks0"),
    "wheel on timestamp": (edit(WHEEL_R, WHEEL_R.replace("Ticks1", "SensorTime")),
                           r"'R' reads WMR_ENC_01.SensorTime, the message's timestamp signal"),
    "wheel on counter": (edit(WHEEL_R, WHEEL_R.replace("Ticks1", "Counter")),
                         r"rolling counter signal|exceeds the 4-bit signal WMR_ENC_01.Counter"),
    "negative speed scale": (edit("scale = 0.8680555555555556", "scale = -0.8680555555555556", SPEEDS),
                             r"\[\[wheel\]\] 'RL': scale of a speed signal must be > 0"),
    "name number": (edit('name = "L"', "name = 7"), r"\[\[wheel\]\] entry 1 name must be a non-empty string, got int 7"),
    "odometry function": (edit('odometry = "DiffDriveOdometry"', 'odometry = "wrap_delta"'),
                          r"drive.odometry must be one of DiffDriveOdometry, .*got 'wrap_delta'"),
    "odometry builtins": (edit('odometry = "DiffDriveOdometry"', 'odometry = "__builtins__"'),
                          r"drive.odometry must be one of .*got '__builtins__'"),
    "odometry number": (edit('odometry = "DiffDriveOdometry"', "odometry = 5"), r"drive.odometry must be one of .*got 5"),
    "params lack r": (edit("r = 0.05, ", ""), r"drive.params of DiffDriveOdometry lacks r"),
    "bits string": (edit("bits = 16", 'bits = "16"'), r"drive.params.bits must be an integer, got str '16'"),
    "unknown param": (edit("cpr = 4096", "cprr = 4096"), r"unknown key 'cprr' \(did you mean 'cpr'\?\)"),
    "unknown top": (edit("[[wheel]]", "[[wheels]]"), r"top level: unknown key 'wheels' \(did you mean 'wheel'\?\)"),
    "unknown protection": (edit("data_id = true", "dataid = true"),
                           r"\[message.WMR_ENC_01\]: unknown key 'dataid' \(did you mean 'data_id'\?\)"),
    "negative params": (edit("r = 0.05", "r = -0.05"), r"drive.params of DiffDriveOdometry: r must be"),
    "max speed": (edit("max_wheel_speed = 40.0", "max_wheel_speed = 0"), r"drive.max_wheel_speed \[rad/s\] must be > 0"),
    "gate": (BASE + "\n[gate]\nresync_frames = 1\n", r"gate.resync_frames must be >= 2, got 1"),
    "gate type": (BASE + "\n[gate]\nmax_time_step = \"10\"\n", r"gate.max_time_step must be a finite number"),
    "wheel count": (edit(WHEEL_R, ""), r"DiffDriveOdometry takes 2 wheel counts"),
    "timeout bool": (edit("data_id = true", "data_id = true\ntimeout = true"), r"timeout must be > 0 s, got True"),
}


@pytest.fixture(scope="module")
def log(tmp_path_factory):
    p = tmp_path_factory.mktemp("log") / "one.log"
    with can.Logger(str(p)) as w:
        w.on_message_received(can.Message(arbitration_id=0x100, data=bytes(8), is_extended_id=False, channel=0))
    return p


@pytest.mark.parametrize("name", list(CASES))
def test_malformed_mapping_exits_2_naming_the_key(name, tmp_path, log, capsys):
    text, match = CASES[name]
    m = tmp_path / "m.toml"
    m.write_text(text)
    with pytest.raises(SystemExit) as e:
        cli.main(["replay", str(log), "--map", str(m)])
    assert e.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert "Traceback" not in "\n".join(err)
    assert err[-1].startswith("can-bridge replay: error: mapping file") and str(m) in err[-1]
    import re
    assert re.search(match, err[-1]), err[-1]


def test_the_shipped_mappings_pass_the_schema():
    for p in sorted(mapping.MAPS.glob("*.toml")):
        bm = mapping.load(p)
        assert bm.estimator().n_wheels == len(bm.wheels)
    assert mapping.load(mapping.builtin("diffdrive")).wheels[0].max_speed == 40.0
