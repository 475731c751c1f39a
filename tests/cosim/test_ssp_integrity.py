"""SSP import/export integrity: values with units, transformations, parameter sets, malformed
and hostile archives. Archives are generated here; every refusal is checked for exit status 2
and a message naming the file and attribute/parameter (``co-sim run`` in-process)."""

import struct
import zipfile

import numpy as np
import pytest

from co_sim.archive import UnsafeArchive, parse_xml
from co_sim.ssp import export_ssp, import_ssp
from co_sim.system import System, SystemDefinitionError
from integrity_fmus import build, rewrite_fmu, ssd, ssp, wheel
from wmr_fmu.apps.cosim import main as cli


@pytest.fixture(scope="module")
def fmus(tmp_path_factory):
    return build(tmp_path_factory.mktemp("integrity_fmus"))


def run_cli(path, capsys, *args, out=None):
    out = out or path.with_suffix(".csv")
    code = cli(["run", str(path), "--out", str(out), *args])
    cap = capsys.readouterr()
    assert "Traceback" not in cap.err
    return code, cap.err, out


def real(name, value, unit=None):
    u = f' unit="{unit}"' if unit else ""
    return f'<ssv:Parameter name="{name}"><ssv:Real value="{value}"{u}/></ssv:Parameter>'


def integer(name, value):
    return f'<ssv:Parameter name="{name}"><ssv:Integer value="{value}"/></ssv:Parameter>'


def wheel_ssp(tmp_path, fmus, params, units="", name="w.ssp", **kw):
    return ssp(tmp_path / name, ssd(wheel(params), units=units, **kw), {"resources/Wheel.fmu": fmus["Wheel"]})


# -- values with units -------------------------------------------------------------------------

@pytest.mark.parametrize("unit, units, r", [
    ("mm", "", 0.05),  # a known scaling of m
    ("mm", '<ssd:Units><ssc:Unit name="mm"><ssc:BaseUnit m="1" factor="0.001"/></ssc:Unit></ssd:Units>', 0.05),
    ("in", '<ssd:Units><ssc:Unit name="in"><ssc:BaseUnit m="1" factor="0.0254"/></ssc:Unit></ssd:Units>', 1.27),
    ("m", "", 50.0),
])
def test_ssv_value_with_unit_is_converted_to_the_fmu_unit(fmus, tmp_path, unit, units, r):
    path = wheel_ssp(tmp_path, fmus, real("r", 50, unit) + real("omega", 2.0), units)
    with import_ssp(path) as s:
        assert s.system.instances["robot"].parameters["r"] == pytest.approx(r, rel=1e-15)
        res = s.system.run(stop=1.0, step=0.1)
    np.testing.assert_allclose(res["robot.x"], r * 2.0 * np.arange(11) * 0.1, rtol=1e-12)


@pytest.mark.parametrize("unit, units, why", [
    ("furlong", "", "unit 'furlong' is not defined"),
    ("s", "", "unit 's' is not a scaling of the FMU variable's unit 'm'"),
    ("mm", '<ssd:Units><ssc:Unit name="mm"><ssc:BaseUnit s="1" factor="0.001"/></ssc:Unit></ssd:Units>',
     "unit 'mm' is not a scaling"),  # the SSP's own definition wins over the built-in one
])
def test_ssv_value_with_unknown_or_incompatible_unit_is_refused(fmus, tmp_path, capsys, unit, units, why):
    path = wheel_ssp(tmp_path, fmus, real("r", 50, unit), units)
    code, err, out = run_cli(path, capsys)
    assert code == 2 and str(path) in err and "parameter 'r' of 'robot'" in err and why in err
    assert not out.exists()


# -- export keeps transformations, one parameter set name ----------------------------------------

def robot_system(fmus, label=True):
    s = System("robotsys")
    s.add_fmu("drive", fmus["Gain"], parameters={"k": 0.0, "b": 2.0})
    s.add_fmu("robot", fmus["Wheel"], parameters={"r": 0.04, "cpr": 7, "forward": True,
                                                  **({"label": "abc"} if label else {})})
    s.connect("drive.y", "robot.omega", factor=3.0, offset=0.25)
    return s


def test_export_keeps_linear_transformation(fmus, tmp_path):
    s = robot_system(fmus)
    a = s.run(stop=1.0, step=0.1)
    # omega = 3 * drive.y + 0.25; drive.y is 0 until its first step, then 2
    x = 0.04 * 0.1 * np.cumsum([0.25] + [6.25] * 9)
    np.testing.assert_allclose(a["robot.x"][1:], x, rtol=1e-12)
    path = export_ssp(s, tmp_path / "r.ssp", step=0.1, stop=1.0)
    with zipfile.ZipFile(path) as zf:
        root = parse_xml(zf.read("SystemStructure.ssd"), "ssd")
    lt = root.find(".//{*}Connection/{http://ssp-standard.org/SSP1/SystemStructureCommon}LinearTransformation")
    assert (lt.get("factor"), lt.get("offset")) == ("3.0", "0.25")
    with import_ssp(path) as imp:
        b = imp.system.run(stop=1.0, step=0.1)
    assert np.array_equal(a.values, b.values) and np.array_equal(a.time, b.time)


ECOS = """
import ctypes, glob, json, sys
for lib in sorted(glob.glob(sys.prefix + "/lib/libtbb.so.12*")):
    ctypes.CDLL(lib, mode=ctypes.RTLD_GLOBAL)  # ecospy's library needs it; pip's tbb puts it here
from ecospy import EcosSimulation
sim = EcosSimulation(ssp_path=sys.argv[1], step_size=0.1)
sim.init(parameter_set=sys.argv[2])
sim.step_until(1.0)
print(json.dumps([sim.get_real("robot::x"), sim.get_integer("robot::count"), sim.get_integer("robot::tag")]))
sim.terminate()
sim.free()
"""


LIBCOSIM = """
import json, sys
from co_sim.reference import run_libcosim
_, out, _ = run_libcosim(sys.argv[1], 1.0, 0.1, ["robot.x"])
print(json.dumps(out["robot.x"].tolist()))
"""


def child(script, *args):
    """Run script in a child Python with this tree's co_sim; its last stdout line as JSON."""
    import json
    import os
    import subprocess
    import sys
    from pathlib import Path
    root = str(Path(__file__).resolve().parents[2])
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([root, os.environ.get("PYTHONPATH", "")])}
    p = subprocess.run([sys.executable, "-c", script, *map(str, args)], capture_output=True, text=True,
                       timeout=120, env=env)
    assert p.returncode == 0, p.stderr[-2000:]
    return json.loads(p.stdout.strip().splitlines()[-1])


def run_ecos(path, parameter_set="initialValues"):
    """ecos in a child process (it loads the pythonfmu FMUs into its own interpreter state)."""
    import importlib.util
    if importlib.util.find_spec("ecospy") is None:
        pytest.skip("ecospy is not installed (pip install ecospy tbb)")
    return child(ECOS, path, parameter_set)


def test_exported_ssp_runs_alike_in_ecos_libcosim_and_fmpy(fmus, tmp_path):
    s = robot_system(fmus)
    ours = s.run(stop=1.0, step=0.1)
    path = export_ssp(s, tmp_path / "r.ssp", step=0.1, stop=1.0)
    with zipfile.ZipFile(path) as zf:
        names = {parse_xml(zf.read(n), n).get("name") for n in zf.namelist() if n.endswith(".ssv")}
    assert names == {"initialValues"}  # one set for the system: what ecos applies by name
    x, count, tag = run_ecos(path)
    assert x == pytest.approx(ours["robot.x"][-1], rel=1e-12) and x != pytest.approx(0.2825)  # r = 0.05
    assert count == 7 * 10 and tag == 3
    from co_sim.reference import run_fmpy_ssp
    np.testing.assert_allclose(child(LIBCOSIM, path), ours["robot.x"][1:], rtol=1e-12)
    # fmpy.ssp neither sets String parameters nor reads LinearTransformation (its read_ssd
    # drops it): the same system without either, and connections starting at 0 as fmpy's do
    plain = robot_system(fmus, label=False)
    plain.transforms.clear()
    ref = plain.run(stop=1.0, step=0.1, init_exchange=False)
    _, fp, _ = run_fmpy_ssp(export_ssp(plain, tmp_path / "f.ssp", step=0.1, stop=1.0), 1.0, 0.1, ["robot.x"])
    np.testing.assert_allclose(fp["robot.x"], ref["robot.x"][1:], rtol=1e-12)
    np.testing.assert_allclose(fp["robot.x"], 0.04 * 0.1 * 2.0 * np.arange(10), rtol=1e-12, atol=1e-15)


# -- integers, step-size hints ---------------------------------------------------------------

@pytest.mark.parametrize("cpr", [4294971392, -4294963200, 2 ** 31])
def test_integer_parameter_outside_int32_is_refused(fmus, tmp_path, capsys, cpr):
    path = wheel_ssp(tmp_path, fmus, integer("cpr", cpr))
    code, err, _ = run_cli(path, capsys)
    assert code == 2 and str(path) in err
    assert f"robot.cpr = {cpr} is outside the FMI 2 Integer (int32) range [-2147483648, 2147483647]" in err
    s = System("s")
    with pytest.raises(SystemDefinitionError, match=r"robot\.cpr = %d is outside" % cpr):
        s.add_fmu("robot", fmus["Wheel"], parameters={"cpr": cpr})
    with pytest.raises(SystemDefinitionError, match=r"robot\.cpr = 2\.5 is not an integer"):
        System("s").add_fmu("robot", fmus["Wheel"], parameters={"cpr": 2.5})


def test_integer_parameter_at_int32_limit_runs_exactly(fmus, tmp_path):
    s = System("s")
    s.add_fmu("robot", fmus["Wheel"], parameters={"cpr": 2 ** 31 - 1})
    r = s.run(stop=0.1, step=0.1)  # one step: count = cpr, still inside int32
    assert r["robot.count"][-1] == 2 ** 31 - 1


@pytest.mark.parametrize("hint, why", [
    ("1e300", "StepSizeHint value=1e+300 is longer than the experiment (1.0 s)"),
    ("inf", "StepSizeHint value='inf' is not a finite number > 0"),
    ("-0.1", "StepSizeHint value='-0.1' is not a finite number > 0"),
])
def test_step_size_hint_that_never_publishes_is_refused(fmus, tmp_path, capsys, hint, why):
    extra = (f'<ssd:Annotations><ssc:Annotation type="com.opensimulationplatform">'
             f'<osp:StepSizeHint value="{hint}"/></ssc:Annotation></ssd:Annotations>')
    path = ssp(tmp_path / "h.ssp", ssd(wheel(real("omega", 1.0), extra=extra)), {"resources/Wheel.fmu": fmus["Wheel"]})
    code, err, _ = run_cli(path, capsys)
    assert code == 2 and str(path) in err and "'robot'" in err and why in err


def test_rate_longer_than_the_run_is_refused(fmus):
    s = System("s")
    s.add_fmu("robot", fmus["Wheel"], rate=11)
    with pytest.raises(ValueError, match=r"instance 'robot' steps every 11 base steps .* longer than the run "
                                         r"\(10 steps\): it would never publish outputs"):
        s.run(stop=1.0, step=0.1)


# -- the FMU refuses a parameter ---------------------------------------------------------------

def test_cli_reports_the_fmus_refusal_of_a_parameter(fmus, tmp_path, capsys):
    path = wheel_ssp(tmp_path, fmus, integer("cpr", -5))
    code, err, _ = run_cli(path, capsys)
    assert code == 2 and "IndexError" not in err
    assert "instance 'robot'" in err and "cpr must be > 0, got -5" in err


# -- malformed SSPs ----------------------------------------------------------------------------

def _patch_central(path, name, offset, fmt, value, local_offset=None):
    """Overwrite a field of entry name's central-directory record (and local header)."""
    data = bytearray(path.read_bytes())
    with zipfile.ZipFile(path) as zf:
        info = zf.getinfo(name)
    enc = name.encode()
    i = 0
    while True:
        i = data.find(b"PK\x01\x02", i)
        n = struct.unpack_from("<H", data, i + 28)[0]
        if bytes(data[i + 46:i + 46 + n]) == enc:
            break
        i += 4
    struct.pack_into(fmt, data, i + offset, value)
    if local_offset is not None:
        struct.pack_into(fmt, data, info.header_offset + local_offset, value)
    path.write_bytes(bytes(data))
    return path


def _malformed(kind, tmp_path, fmus):
    """(path of the SSP, text the refusal must contain)."""
    w = {"resources/Wheel.fmu": fmus["Wheel"]}
    p = tmp_path / f"{kind}.ssp"
    if kind.startswith("experiment:"):
        attr, val = kind.split(":")[1:]
        exp = {"startTime": "0", "stopTime": "1"}
        step = "0.1"
        if attr == "baseStepSize":
            step = val
        else:
            exp[attr] = val
        ssp(p, ssd(wheel(), experiment=" ".join(f'{k}="{v}"' for k, v in exp.items()), step=step), w)
        return p, f"{attr}={val!r} is not a finite number"
    if kind in ("fmi1", "fmi4"):
        v = {"fmi1": "1.0", "fmi4": "4.0"}[kind]
        fmu = rewrite_fmu(fmus["Wheel"], tmp_path / f"{kind}.fmu",
                          lambda t: t.replace('fmiVersion="2.0"', f'fmiVersion="{v}"'))
        ssp(p, ssd(wheel()), {"resources/Wheel.fmu": fmu})
        return p, f"fmiVersion '{v}' is not supported"
    if kind == "no_binary":
        fmu = rewrite_fmu(fmus["Wheel"], tmp_path / "nb.fmu", drop=("binaries/",))
        ssp(p, ssd(wheel()), {"resources/Wheel.fmu": fmu})
        return p, "no binary binaries/linux64/Wheel.so"
    if kind == "no_cosimulation":
        import re
        fmu = rewrite_fmu(fmus["Wheel"], tmp_path / "nc.fmu",
                          lambda t: re.sub(r"<CoSimulation[^>]*?(/>|>.*?</CoSimulation>)", "", t, flags=re.S))
        ssp(p, ssd(wheel()), {"resources/Wheel.fmu": fmu})
        return p, "has no CoSimulation element"
    if kind == "model_identifier":
        fmu = rewrite_fmu(fmus["Wheel"], tmp_path / "mi.fmu",
                          lambda t: t.replace('modelIdentifier="Wheel"', 'modelIdentifier="../../../../tmp/evil"'))
        ssp(p, ssd(wheel()), {"resources/Wheel.fmu": fmu})
        return p, "modelIdentifier '../../../../tmp/evil' is not a plain file name"
    if kind == "ssv_value_missing":
        ssp(p, ssd(wheel('<ssv:Parameter name="r"><ssv:Real/></ssv:Parameter>')), w)
        return p, "parameter 'r' has no value attribute"
    if kind == "ssv_value_text":
        ssp(p, ssd(wheel('<ssv:Parameter name="cpr"><ssv:Integer value="many"/></ssv:Parameter>')), w)
        return p, "parameter 'cpr' value 'many' is not a valid Integer"
    if kind == "entry_dot":
        ssp(p, ssd(wheel()), {**w, ".": b"x"})
        return p, "entry '.' is not a file or folder name"
    if kind == "file_then_dir":
        ssp(p, ssd(wheel()), {"resources": b"x", **w})
        return p, "entry 'resources/Wheel.fmu' clashes with another entry"
    if kind == "long_name":
        ssp(p, ssd(wheel()), {**w, "a" * 300: b"x"})
        return p, "is longer than 255 bytes per component"
    if kind == "deflate64":
        ssp(p, ssd(wheel()), {**w, "resources/extra.txt": b"hello"}, method=zipfile.ZIP_STORED)
        _patch_central(p, "resources/extra.txt", 10, "<H", 9, local_offset=8)
        return p, "entry 'resources/extra.txt' uses compression method 9"
    if kind == "lying_size":
        ssp(p, ssd(wheel()), {**w, "resources/extra.txt": b"hello world " * 100})
        _patch_central(p, "resources/extra.txt", 24, "<I", 100)  # states 100 bytes, holds 1200
        return p, "entry 'resources/extra.txt'"
    if kind == "lying_size_larger":
        ssp(p, ssd(wheel()), {**w, "resources/extra.txt": b"hello world " * 100})
        _patch_central(p, "resources/extra.txt", 24, "<I", 5000)
        return p, "entry 'resources/extra.txt' has 1200 bytes, not its stated size 5000"
    if kind == "doctype_after_comment":
        text = ssd(wheel(), head="<!--" + "x" * 5000 + "-->\n<!DOCTYPE x [<!ENTITY a 'b'>]>")
        ssp(p, text, w)
        return p, "DOCTYPE/ENTITY declarations are not allowed"
    if kind == "doctype_utf16":
        text = ssd(wheel(), head="<!DOCTYPE x>").replace('encoding="UTF-8"', 'encoding="UTF-16"')
        ssp(p, text.encode("utf-16"), w)
        return p, "DOCTYPE/ENTITY declarations are not allowed"
    if kind == "doctype_in_fmu":
        fmu = rewrite_fmu(fmus["Wheel"], tmp_path / "dt.fmu",
                          lambda t: t.replace("<fmiModelDescription", "<!--" + "y" * 5000 + "--><!DOCTYPE f>"
                                              "<fmiModelDescription", 1))
        ssp(p, ssd(wheel()), {"resources/Wheel.fmu": fmu})
        return p, "modelDescription.xml: DOCTYPE/ENTITY declarations are not allowed"
    raise AssertionError(kind)


MALFORMED = ["experiment:stopTime:inf", "experiment:stopTime:-inf", "experiment:startTime:inf",
             "experiment:startTime:-inf", "experiment:stopTime:abc", "experiment:baseStepSize:abc",
             "experiment:baseStepSize:nan", "fmi1", "fmi4", "no_binary", "no_cosimulation", "model_identifier",
             "ssv_value_missing", "ssv_value_text", "entry_dot", "file_then_dir", "long_name", "deflate64",
             "lying_size", "lying_size_larger", "doctype_after_comment", "doctype_utf16", "doctype_in_fmu"]


@pytest.mark.parametrize("kind", MALFORMED)
def test_malformed_ssp_is_refused_naming_file_and_attribute(fmus, tmp_path, capsys, kind):
    path, why = _malformed(kind, tmp_path, fmus)
    code, err, out = run_cli(path, capsys)
    assert code == 2, err
    assert str(path) in err and why in err, err
    assert not out.exists()


def test_utf16_ssd_without_doctype_is_read(fmus, tmp_path):
    text = ssd(wheel(real("r", 0.5) + real("omega", 1.0))).replace('encoding="UTF-8"', 'encoding="UTF-16"')
    path = ssp(tmp_path / "u16.ssp", text.encode("utf-16"), {"resources/Wheel.fmu": fmus["Wheel"]})
    with import_ssp(path) as s:
        assert s.system.run(stop=1.0, step=0.1)["robot.x"][-1] == pytest.approx(0.5, rel=1e-12)


def test_loop_not_converged_is_reported_with_results_kept(fmus, tmp_path, capsys):
    s = System("loop")
    s.add_fmu("a", fmus["Gain"], parameters={"k": 2.0, "b": 1.0})
    s.add_fmu("b", fmus["Gain"], parameters={"k": 2.0})
    s.connect("a.y", "b.u")
    s.connect("b.y", "a.u")
    path = export_ssp(s, tmp_path / "loop.ssp", step=0.1, stop=1.0, algorithm="gauss-seidel")
    code, err, out = run_cli(path, capsys)
    assert code == 1 and "algebraic loop a -> b did not converge at t = 0 s" in err
    assert "results up to t = 0 s kept in" in err and out.exists()


# -- zip bombs ---------------------------------------------------------------------------------

def test_entry_below_one_mib_with_bomb_ratio_is_refused(fmus, tmp_path):
    path = ssp(tmp_path / "b.ssp", ssd(wheel()), {"resources/Wheel.fmu": fmus["Wheel"],
                                                  "resources/z.bin": bytes(512 * 1024)})
    with pytest.raises(UnsafeArchive, match=r"entry 'resources/z\.bin' expands 524288 bytes from \d+ "
                                            r"\(ratio above 100\)"):
        import_ssp(path)


def test_many_small_bomb_entries_are_refused_by_the_archive_ratio(fmus, tmp_path):
    files = {f"resources/z{i}.bin": bytes(60 * 1024) for i in range(1000)}
    path = ssp(tmp_path / "b.ssp", ssd(wheel()), {"resources/Wheel.fmu": fmus["Wheel"], **files})
    with pytest.raises(UnsafeArchive, match=r"b\.ssp: expands \d+ bytes from \d+ \(ratio above 100\)"):
        import_ssp(path)


def test_cap_is_per_ssp_including_its_fmus(fmus, tmp_path):
    with zipfile.ZipFile(fmus["Wheel"]) as zf:
        fmu_bytes = sum(i.file_size for i in zf.infolist())
    comps = "".join(wheel(name=f"w{i}", source=f"resources/W{i}.fmu") for i in range(3))
    path = ssp(tmp_path / "many.ssp", ssd(comps), {f"resources/W{i}.fmu": fmus["Wheel"] for i in range(3)})
    ssp_bytes = sum(i.file_size for i in zipfile.ZipFile(path).infolist())
    cap = ssp_bytes + 2 * fmu_bytes + fmu_bytes // 2  # each FMU alone fits; all three do not
    with pytest.raises(UnsafeArchive, match=r"W2\.fmu: (uncompressed size|extraction) exceeds %d bytes" % cap):
        import_ssp(path, max_total=cap)
    with import_ssp(path, max_total=ssp_bytes + 3 * fmu_bytes) as s:
        assert sorted(s.system.instances) == ["w0", "w1", "w2"]
