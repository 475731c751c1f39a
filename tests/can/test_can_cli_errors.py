"""Every `can-bridge` error path is one line on stderr and exit 2, never a traceback (issue 13.8)."""

import zipfile

import pytest

from co_sim.ssp import export_ssp
from co_sim.system import System
from wmr_fmu.apps import canbridge as cli


@pytest.fixture
def empty_ssp(tmp_path):
    return export_ssp(System("e"), tmp_path / "e.ssp", step=0.01, stop=0.05)


@pytest.fixture
def unsafe_ssp(tmp_path, empty_ssp):
    with zipfile.ZipFile(empty_ssp) as z:
        ssd = z.read("SystemStructure.ssd").decode()
    ssd = ssd.replace("<ssd:Elements/>", '<ssd:Elements><ssd:Component name="x" source="../../evil.fmu"/>'
                                         "</ssd:Elements>")
    p = tmp_path / "unsafe.ssp"
    with zipfile.ZipFile(p, "w") as z:
        z.writestr("SystemStructure.ssd", ssd)
    return p


def fails(capsys, argv, *needles):
    with pytest.raises(SystemExit) as e:
        cli.main(argv)
    err = capsys.readouterr().err.strip()
    assert e.value.code == 2, err
    assert "Traceback" not in err
    last = err.splitlines()[-1]
    for n in needles:
        assert n in last, last
    return last


def test_hil_error_paths_exit_2(capsys, tmp_path, empty_ssp, unsafe_ssp):
    virt = ["--interface", "virtual", "--channel", "hil-err"]
    fails(capsys, ["hil", str(tmp_path / "none.ssp"), *virt], "none.ssp", "does not exist")
    fails(capsys, ["hil", str(unsafe_ssp), *virt], "../../evil.fmu", "relative path inside the archive")
    fails(capsys, ["hil", str(empty_ssp), *virt, "--encoder", "nosuch.count"], "nosuch.count", "unknown instance")
    fails(capsys, ["hil", str(empty_ssp), *virt, "--rt-factor", "0"], "--rt-factor must be > 0, got 0.0")
    fails(capsys, ["hil", str(empty_ssp), "--interface", "nosuchif", "--channel", "x"],
          "--interface 'nosuchif' is not a python-can interface")
    fails(capsys, ["hil", str(empty_ssp), *virt, "--map", "nosuchmap"], "no built-in mapping 'nosuchmap'")
    fails(capsys, ["hil", str(empty_ssp), *virt, "--encoder", "a.b", "--encoder", "c.d", "--encoder", "e.f"],
          "at most 2 --encoder/--command")


def test_odometry_unknown_interface_exits_2(capsys):
    fails(capsys, ["odometry", "--interface", "nosuchif", "--channel", "x", "--duration", "0.1"],
          "--interface 'nosuchif' is not a python-can interface")
    fails(capsys, ["odometry", "--interface", "virtuall", "--duration", "0.1"], "did you mean 'virtual'")
    fails(capsys, ["odometry", "--interface", "virtual", "--duration", "0"], "--duration must be > 0 s")


def test_odometry_bad_rt_priority_in_the_environment_exits_2_naming_it(capsys, monkeypatch):
    monkeypatch.setenv("CAN_BRIDGE_RT_PRIORITY", "fifo")
    last = fails(capsys, ["odometry", "--interface", "virtual", "--duration", "0.1"],
                 "CAN_BRIDGE_RT_PRIORITY must be 0", "'fifo'")
    assert "cannot write" not in last


def test_odometry_bus_that_never_opens_exits_1(capsys):
    # socketcan on a channel that does not exist: the bus never opens
    rc = cli.main(["odometry", "--interface", "socketcan", "--channel", "nosuchcan9", "--duration", "0.3"])
    err = capsys.readouterr().err
    assert rc == 1 and "never opened" in err


def test_replay_unknown_format_exits_2(capsys, tmp_path):
    p = tmp_path / "x.txt"
    p.write_text("hello")
    fails(capsys, ["replay", str(p)], "unknown format .txt")


def test_hil_bad_parameter_exits_2(capsys, tmp_path):
    from wmr_fmu.apps.demo import ENCODER
    from wmr_fmu.build import build
    s = System("x")
    s.add_fmu("enc", build(["WheelEncoder"], fmi=(2,))[0], parameters=ENCODER)
    good = export_ssp(s, tmp_path / "x.ssp", step=0.01, stop=0.05)
    args = ["--interface", "virtual", "--channel", "hil-param", "--encoder", "enc.count"]
    for tag, old, new, needles in [("name", 'name="cpr"', 'name="cprr"', ("no parameter 'cprr'", "closest: cpr")),
                                   ("value", 'value="2048"', 'value="-5"', ("enc", "cpr must be in 1..inf, got -5"))]:
        bad = tmp_path / f"{tag}.ssp"
        with zipfile.ZipFile(good) as src, zipfile.ZipFile(bad, "w") as z:
            for n in src.namelist():
                d = src.read(n)
                if n.endswith(".ssv"):
                    assert old.encode() in d
                    d = d.replace(old.encode(), new.encode())
                z.writestr(n, d)
        fails(capsys, ["hil", str(bad), *args], *needles)
