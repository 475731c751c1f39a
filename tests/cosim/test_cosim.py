"""co_sim on tiny FMUs with known behaviour: closed forms, libcosim/fmpy agreement, loops, errors."""

import time
import zipfile

import numpy as np
import pytest

from co_sim.archive import UnsafeArchive, safe_extract
from wmr_fmu.apps.cosim import main as cli_main
from co_sim.component import Component, StepFailed, Variable
from co_sim.results import Result
from co_sim.ssp import export_ssp, import_ssp
from co_sim.system import AlgebraicLoopError, System, SystemDefinitionError
from fmus_for_tests import build_all


@pytest.fixture(scope="module")
def fmus(tmp_path_factory):
    return build_all(tmp_path_factory.mktemp("test_fmus"))


def chain(fmus, rate_c=1):
    s = System("chain")
    s.add_fmu("src", fmus["Integrator"], parameters={"x0": 1.0, "u": 0.5})
    s.add_fmu("g", fmus["Gain"], parameters={"k": 3.0, "b": -1.0})
    s.add_fmu("c", fmus["Failing"], parameters={"t_fail": 100.0}, rate=rate_c)
    s.connect("src.y", "g.u")
    return s


def test_open_chain_jacobi_and_gauss_seidel_closed_forms(fmus):
    h, n = 0.1, 10
    t = np.arange(n + 1) * h
    x = 1.0 + 0.5 * t  # src.y, exact for a constant input
    jac = chain(fmus).run(stop=1.0, step=h, algorithm="jacobi")
    gs = chain(fmus).run(stop=1.0, step=h, algorithm="gauss-seidel")
    np.testing.assert_allclose(jac["time"], t, atol=1e-15)
    np.testing.assert_allclose(jac["src.y"], x, atol=1e-14)
    # Jacobi: g steps on src's value at the step start; GS: on src's value at the step end
    np.testing.assert_allclose(jac["g.y"][1:], 3.0 * x[:-1] - 1.0, atol=1e-14)
    np.testing.assert_allclose(gs["g.y"][1:], 3.0 * x[1:] - 1.0, atol=1e-14)
    assert jac["g.y"][0] == 0.0  # no step taken yet: the FMU's initial output
    np.testing.assert_array_equal(jac["c.n"], np.arange(n + 1))


def feedback(fmus, a):
    s = System("decay")
    s.add_fmu("x", fmus["Integrator"], parameters={"x0": 1.0})
    s.add_fmu("k", fmus["Gain"], parameters={"k": -a})
    s.connect("x.y", "k.u")
    s.connect("k.y", "x.u")
    return s


def test_feedback_loop_gauss_seidel_is_explicit_euler(fmus):
    a, h, n = 2.0, 0.05, 40
    sim = feedback(fmus, a).build("gauss-seidel")
    assert sim.order == ["k", "x"]  # the loop is broken at x.y, which has no feedthrough
    r = sim.run(stop=n * h, step=h)
    np.testing.assert_allclose(r["x.y"], (1 - a * h) ** np.arange(n + 1), rtol=1e-13)


def test_feedback_loop_jacobi_is_the_delayed_recurrence(fmus):
    # x_{k+1} = x_k - a h x_{k-1}, x_1 = x_0 (k.y starts at 0): roots of l^2 - l + a h = 0
    a, h, n = 2.0, 0.05, 40
    r = feedback(fmus, a).run(stop=n * h, step=h, algorithm="jacobi")
    l1, l2 = np.roots([1.0, -1.0, a * h])
    c1, c2 = np.linalg.solve([[1, 1], [l1, l2]], [1.0, 1.0])
    k = np.arange(n + 1)
    np.testing.assert_allclose(r["x.y"], np.real(c1 * l1 ** k + c2 * l2 ** k), rtol=1e-12)


def test_multi_rate_instance_steps_every_third_base_step(fmus):
    s = System("mr")
    s.add_fmu("slow", fmus["Integrator"], parameters={"x0": 0.0, "u": 2.0}, rate=3)
    s.add_fmu("c", fmus["Failing"], parameters={"t_fail": 100.0}, rate=3)
    r = s.run(stop=1.2, step=0.1)
    k = np.arange(13)
    macro = k // 3  # macro steps completed by t_k; outputs appear at the end of each
    np.testing.assert_array_equal(r["c.n"], macro)
    np.testing.assert_allclose(r["slow.y"], 2.0 * 0.3 * macro, atol=1e-14)


def test_exported_ssp_runs_the_same_in_libcosim_and_fmpy(fmus, tmp_path):
    from co_sim.reference import run_fmpy_ssp, run_libcosim
    s = chain(fmus, rate_c=2)
    ours = s.run(stop=1.0, step=0.1)
    ssp = export_ssp(s, tmp_path / "chain.ssp", step=0.1, stop=1.0)
    t, lc, _ = run_libcosim(ssp, 1.0, 0.1, ["src.y", "g.y", "c.y"])
    np.testing.assert_allclose(t["c.y"], 0.2 * np.arange(1, 6), atol=1e-12)
    np.testing.assert_allclose(lc["src.y"], ours["src.y"][1:], rtol=0, atol=1e-9)
    np.testing.assert_allclose(lc["g.y"], ours["g.y"][1:], rtol=0, atol=1e-9)
    np.testing.assert_allclose(lc["c.y"], ours["c.y"][2::2], rtol=0, atol=1e-9)  # c samples at its rate
    # fmpy runs every component at the base rate, so compare the single-rate chain
    s1 = chain(fmus)
    ours1 = s1.run(stop=1.0, step=0.1)
    t, fp, _ = run_fmpy_ssp(export_ssp(s1, tmp_path / "chain1.ssp", step=0.1, stop=1.0), 1.0, 0.1,
                            ["src.y", "g.y", "c.y"])
    np.testing.assert_allclose(t, ours1["time"][1:], atol=1e-12)
    np.testing.assert_allclose(fp["src.y"], ours1["src.y"][1:], atol=1e-12)
    np.testing.assert_allclose(fp["c.y"], ours1["c.y"][1:], atol=1e-12)
    # fmpy's connectors start at 0 instead of the outputs after initialisation: first step differs
    np.testing.assert_allclose(fp["g.y"][1:], ours1["g.y"][2:], atol=1e-12)
    assert fp["g.y"][0] == -1.0 and ours1["g.y"][1] == 2.0
    zero = chain(fmus).run(stop=1.0, step=0.1, init_exchange=False)
    np.testing.assert_allclose(fp["g.y"], zero["g.y"][1:], atol=1e-12)


def test_ssp_round_trip_keeps_parameters_rates_and_results(fmus, tmp_path):
    s = chain(fmus, rate_c=2)
    a = s.run(stop=1.0, step=0.1)
    ssp = import_ssp(export_ssp(s, tmp_path / "c.ssp", step=0.1, stop=1.0, algorithm="gauss-seidel"))
    try:
        assert (ssp.step, ssp.stop, ssp.algorithm) == (0.1, 1.0, "gauss-seidel")
        assert ssp.system.instances["c"].rate == 2
        b = ssp.system.run(stop=ssp.stop, step=ssp.step)
        np.testing.assert_array_equal(a.values[:a.n_rows], b.values[:b.n_rows])
    finally:
        ssp.close()


def foreign_ssd(source="resources/Gain.fmu", extra=""):
    """An SSD as OMSimulator/sspgen style tools write it: inline parameter values, LinearTransformation."""
    return f"""<?xml version="1.0" encoding="UTF-8"?>
<ssd:SystemStructureDescription xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon"
  xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription"
  xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues" name="foreign" version="1.0">
 <ssd:System name="root">
  <ssd:Elements>
   <ssd:Component name="I" type="application/x-fmu-sharedlibrary" source="resources/Integrator.fmu">
    <ssd:Connectors><ssd:Connector name="y" kind="output"><ssc:Real unit="m"/></ssd:Connector></ssd:Connectors>
    <ssd:ParameterBindings><ssd:ParameterBinding><ssd:ParameterValues>
     <ssv:ParameterSet version="1.0" name="p"><ssv:Parameters>
      <ssv:Parameter name="x0"><ssv:Real value="2.0"/></ssv:Parameter>
      <ssv:Parameter name="u"><ssv:Real value="1.0"/></ssv:Parameter>
     </ssv:Parameters></ssv:ParameterSet>
    </ssd:ParameterValues></ssd:ParameterBinding></ssd:ParameterBindings>
   </ssd:Component>
   <ssd:Component name="G" type="application/x-fmu-sharedlibrary" source="{source}">
    <ssd:Connectors><ssd:Connector name="u" kind="input"><ssc:Real/></ssd:Connector></ssd:Connectors>
   </ssd:Component>
  </ssd:Elements>
  <ssd:Connections>
   <ssd:Connection startElement="I" startConnector="y" endElement="G" endConnector="u">
    <ssc:LinearTransformation factor="10.0" offset="0.5"/>
   </ssd:Connection>
  </ssd:Connections>
 </ssd:System>
 {extra}
 <ssd:DefaultExperiment startTime="0.0" stopTime="0.5"/>
</ssd:SystemStructureDescription>"""


def write_ssp(path, ssd, fmus, entries=()):
    with zipfile.ZipFile(path, "w") as zf:
        zf.writestr("SystemStructure.ssd", ssd)
        zf.write(fmus["Integrator"], "resources/Integrator.fmu")
        zf.write(fmus["Gain"], "resources/Gain.fmu")
        for name, data in entries:
            zf.writestr(name, data, compress_type=zipfile.ZIP_DEFLATED)
    return path


def test_ssp_written_by_another_tool_runs_here(fmus, tmp_path):
    ssp = import_ssp(write_ssp(tmp_path / "f.ssp", foreign_ssd(), fmus))
    try:
        r = ssp.system.run(stop=ssp.stop, step=0.1, algorithm="gauss-seidel")
    finally:
        ssp.close()
    t = r["time"]
    np.testing.assert_allclose(r["I.y"], 2.0 + t, atol=1e-14)
    np.testing.assert_allclose(r["G.y"][1:], 10.0 * (2.0 + t[1:]) + 0.5, atol=1e-12)


def test_algebraic_loop_is_named_and_iterated_to_its_fixed_point(fmus):
    ka, ba, kb, bb = 0.5, 1.0, -0.8, 2.0
    s = System("loop")
    s.add_fmu("a", fmus["Gain"], parameters={"k": ka, "b": ba})
    s.add_fmu("b", fmus["Gain"], parameters={"k": kb, "b": bb})
    s.connect("a.y", "b.u")
    s.connect("b.y", "a.u")
    assert s.algebraic_loops() == [["a.u", "a.y", "b.u", "b.y"]]
    r = s.run(stop=0.3, step=0.1, algorithm="gauss-seidel", loop_tol=1e-13)
    ya = (ka * bb + ba) / (1 - ka * kb)  # y_a = ka (kb y_a + bb) + ba
    np.testing.assert_allclose(r["a.y"][1:], ya, rtol=1e-12)
    np.testing.assert_allclose(r["b.y"][1:], kb * ya + bb, rtol=1e-12)


def test_algebraic_loop_without_state_access_is_refused_by_name(fmus):
    s = System("loop")
    s.add_fmu("a", fmus["GainNoState"])
    s.add_fmu("b", fmus["Gain"])
    s.connect("a.y", "b.u")
    s.connect("b.y", "a.u")
    with pytest.raises(AlgebraicLoopError, match=r"a\.u -> a\.y -> b\.u -> b\.y -> a\.u.*a cannot get/set"):
        s.build("gauss-seidel")


def test_diverging_loop_reports_time_and_iterations(fmus):
    s = System("loop")
    s.add_fmu("a", fmus["Gain"], parameters={"k": 2.0, "b": 1.0})
    s.add_fmu("b", fmus["Gain"], parameters={"k": 1.5})
    s.connect("a.y", "b.u")
    s.connect("b.y", "a.u")
    with pytest.raises(RuntimeError, match=r"did not converge at t = 0 s within 20 iterations"):
        s.run(stop=0.2, step=0.1, algorithm="gauss-seidel", loop_max_iter=20)


@pytest.mark.parametrize("src,dst,msg", [
    ("src.yy", "g.u", r"instance 'src' has no variable 'yy' \(closest: y\)"),
    ("srx.y", "g.u", r"unknown instance 'srx' \(closest: src"),
    ("src.y", "c.n", r"c\.n is a output, not an input"),
    ("src.u", "g.u", r"src\.u is a input, not an output"),
    ("c.y", "src.u", r"unit 'rad/s' does not match 'm/s'"),
])
def test_bad_connections_are_refused_at_build(fmus, src, dst, msg):
    s = chain(fmus)
    s.connect(src, dst)
    with pytest.raises(SystemDefinitionError, match=msg):
        s.build()


def test_type_conversions_widen_but_never_narrow(fmus):
    s = System("types")
    s.add_fmu("c", fmus["Failing"], parameters={"t_fail": 100.0})
    s.add_fmu("g", fmus["Gain"], parameters={"k": 2.0})
    s.connect("c.n", "g.u")  # Integer -> Real
    r = s.run(stop=0.5, step=0.1, algorithm="gauss-seidel")
    np.testing.assert_allclose(r["g.y"], 2.0 * r["c.n"])
    assert r.data.dtype["c.n"] == np.int64
    t = System("narrow")
    t.add_fmu("g", fmus["Gain"])
    t.add_component(Counter("p", {"q": Variable("q", "input", "Integer")}))
    t.connect("g.y", "p.q")
    with pytest.raises(SystemDefinitionError, match=r"type Real cannot feed Integer"):
        t.build()


def test_missing_fmu_and_duplicate_input_are_named(fmus, tmp_path):
    s = System("s")
    with pytest.raises(SystemDefinitionError, match=r"instance 'm': FMU file .*nowhere\.fmu does not exist"):
        s.add_fmu("m", tmp_path / "nowhere.fmu")
    s.add_fmu("a", fmus["Gain"])
    s.add_fmu("b", fmus["Gain"])
    s.connect("a.y", "b.u")
    s.connect("b.y", "b.u")
    with pytest.raises(SystemDefinitionError, match=r"input b\.u is connected twice"):
        s.build()
    with pytest.raises(SystemDefinitionError, match=r"instance 'c' has no parameter 'kk' \(closest: k\)"):
        s.add_fmu("c", fmus["Gain"], parameters={"kk": 1.0})


@pytest.mark.parametrize("entry", ["../evil.txt", "/abs/evil.txt", "a/../../evil.txt", "c:evil.txt"])
def test_archive_entries_escaping_the_folder_are_refused(fmus, tmp_path, entry):
    p = write_ssp(tmp_path / "evil.ssp", foreign_ssd(), fmus, [(entry, "x")])
    with pytest.raises(UnsafeArchive, match="escapes the extraction folder"):
        import_ssp(p)
    assert not (tmp_path / "evil.txt").exists()


def test_component_source_escaping_the_archive_and_missing_fmu(fmus, tmp_path):
    with pytest.raises(UnsafeArchive, match=r"source '\.\./Gain\.fmu' must be a relative path inside"):
        import_ssp(write_ssp(tmp_path / "a.ssp", foreign_ssd("../Gain.fmu"), fmus))
    with pytest.raises(SystemDefinitionError, match=r"component 'G'.*'resources/Nope\.fmu' is missing"):
        import_ssp(write_ssp(tmp_path / "b.ssp", foreign_ssd("resources/Nope.fmu"), fmus))


def test_absurd_sizes_and_xml_entities_are_refused(fmus, tmp_path):
    p = write_ssp(tmp_path / "big.ssp", foreign_ssd(), fmus, [("resources/zeros.bin", b"\0" * (4 << 20))])
    with pytest.raises(UnsafeArchive, match=r"zeros\.bin.*ratio above"):
        safe_extract(p)
    with pytest.raises(UnsafeArchive, match=r"uncompressed size exceeds 1000 bytes"):
        import_ssp(write_ssp(tmp_path / "s.ssp", foreign_ssd(), fmus), max_total=1000)
    bomb = foreign_ssd().replace('<?xml version="1.0" encoding="UTF-8"?>',
                                 '<?xml version="1.0"?><!DOCTYPE lolz [<!ENTITY lol "lol"><!ENTITY lol2 '
                                 '"&lol;&lol;&lol;&lol;">]>').replace('name="foreign"', 'name="&lol2;"')
    with pytest.raises(UnsafeArchive, match="DOCTYPE/ENTITY declarations are not allowed"):
        import_ssp(write_ssp(tmp_path / "x.ssp", bomb, fmus))


def test_step_failure_names_instance_time_log_and_keeps_results(fmus, tmp_path):
    s = System("f")
    s.add_fmu("src", fmus["Integrator"], parameters={"x0": 1.0, "u": 0.5})
    s.add_fmu("motor", fmus["Failing"], parameters={"t_fail": 0.35})
    out = tmp_path / "partial.csv"
    with pytest.raises(StepFailed, match=r"(?s)instance 'motor' failed its step at t = 0\.4 s: doStep\(0\.4, 0\.1\) returned DISCARD.*motor stalled at t=0\.400") as e:
        s.run(stop=1.0, step=0.1, out=out)
    r = e.value.result
    assert r.n_rows == 5 and e.value.instance == "motor" and abs(e.value.time - 0.4) < 1e-12
    back = Result.read_csv(out)
    np.testing.assert_allclose(back["src.y"], 1.0 + 0.5 * np.arange(5) * 0.1, atol=1e-14)
    np.testing.assert_array_equal(back["motor.n"], np.arange(5))


def test_cli_runs_an_ssp_and_writes_units_in_the_header(fmus, tmp_path, capsys):
    ssp = export_ssp(chain(fmus), tmp_path / "c.ssp", step=0.1, stop=1.0)
    out = tmp_path / "r" / "res.csv"
    assert cli_main(["run", str(ssp), "--stop", "0.5", "--step", "0.05", "--algorithm", "gauss-seidel",
                     "--out", str(out), "--plot"]) == 0
    header = out.read_text().splitlines()[0]
    assert header == "time [s],src.y [m],g.y,c.n,c.y [rad/s]"
    back = Result.read_csv(out)
    np.testing.assert_allclose(back["g.y"][1:], 3.0 * (1.0 + 0.5 * back["time"][1:]) - 1.0, atol=1e-13)
    assert (tmp_path / "r" / "res_signals.png").stat().st_size > 1000
    bad = tmp_path / "bad.ssp"
    write_ssp(bad, foreign_ssd(), fmus, [("../x", "")])
    assert cli_main(["run", str(bad), "--stop", "1", "--step", "0.1", "--out", str(out)]) == 2
    assert "escapes the extraction folder" in capsys.readouterr().err


class Counter(Component):
    """A Python component that counts the master's calls; y = 2 * u, evaluated in the step."""

    def __init__(self, name, variables=None, sleep=0.0):
        self.name = name
        self.variables = variables or {"u": Variable("u", "input", unit="m"),
                                       "y": Variable("y", "output", unit="m", depends_on=("u",))}
        self.sleep = sleep
        self.calls = {"set": 0, "step": 0, "get": 0}

    def set_inputs(self, values):
        self.calls["set"] += 1
        super().set_inputs(values)

    def do_step(self, t, h):
        self.calls["step"] += 1
        if self.sleep:
            time.sleep(self.sleep)
        if "y" in self.variables:
            self.set_output("y", 2.0 * self.input("u"))

    def get_outputs(self):
        self.calls["get"] += 1
        return super().get_outputs()


def test_python_component_one_set_step_get_per_step_and_fmu_batches_by_type(fmus):
    s = System("py")
    s.add_fmu("src", fmus["Integrator"], parameters={"x0": 1.0, "u": 0.5})
    p = s.add_component(Counter("p"))
    s.connect("src.y", "p.u")
    r = s.run(stop=1.0, step=0.1, algorithm="gauss-seidel", init_exchange="none")
    assert p.calls == {"set": 10, "step": 10, "get": 11}  # plus the initial read
    p.calls = {"set": 0, "step": 0, "get": 0}
    s.run(stop=1.0, step=0.1, algorithm="gauss-seidel")
    # the default initialisation adds its exchange: in initialisation mode, and once more after
    # it because the Integrator's y changes on leaving it (pythonfmu answers 0 there)
    assert p.calls == {"set": 12, "step": 10, "get": 14}
    np.testing.assert_allclose(r["p.y"][1:], 2.0 * (1.0 + 0.5 * r["time"][1:]), atol=1e-14)
    f = s.instances["src"].component
    assert [g[0] for g in f._in] == [] and [g[0] for g in f._out] == ["Real"]
    c = System("c").add_fmu("c", fmus["Failing"])
    c.bind([], ["n", "y"])
    assert [(g[0], list(g[1])) for g in c._out] == [("Real", [1]), ("Integer", [0])]


def test_real_time_pacing_and_deadline_misses(fmus):
    s = System("rt")
    s.add_component(Counter("p"))
    t0 = time.perf_counter()
    r = s.run(stop=0.2, step=0.01, realtime=True)
    assert time.perf_counter() - t0 >= 0.2 - 1e-3
    assert r.realtime["steps"] == 20
    slow = System("slow")
    slow.add_component(Counter("p", sleep=0.02))
    r = slow.run(stop=0.1, step=0.01, realtime=True)
    assert r.realtime["deadline_misses"] == 10 and r.realtime["max_lateness_s"] > 0.05


def test_algebraic_loop_across_rates_is_refused(fmus):
    s = System("loop")
    s.add_fmu("a", fmus["Gain"])
    s.add_fmu("b", fmus["Gain"], rate=2)
    s.connect("a.y", "b.u")
    s.connect("b.y", "a.u")
    with pytest.raises(AlgebraicLoopError, match=r"one rate to be iterated, got rates \[1, 2\]"):
        s.build("gauss-seidel")
    assert s.build("jacobi").algorithm == "jacobi"  # Jacobi delays every connection: nothing to iterate


class Boom(Counter):
    def do_step(self, t, h):
        if t >= 0.25:
            raise ZeroDivisionError("wheel radius is zero")
        super().do_step(t, h)


def test_python_component_exception_becomes_a_named_step_failure(fmus):
    s = System("py")
    s.add_fmu("src", fmus["Integrator"], parameters={"x0": 1.0, "u": 0.5})
    s.add_component(Boom("hil"))
    s.connect("src.y", "hil.u")
    with pytest.raises(StepFailed, match=r"instance 'hil' failed its step at t = 0\.3 s: "
                                         r"ZeroDivisionError: wheel radius is zero") as e:
        s.run(stop=1.0, step=0.1)
    np.testing.assert_allclose(e.value.result["hil.y"], [0.0, 2.0, 2.1, 2.2], atol=1e-14)


def test_instance_cycle_without_a_variable_loop_is_not_an_algebraic_loop(fmus):
    # a.y depends on a.u only; b feeds a.w, which reaches no output of a within the step
    a = Counter("a", {"u": Variable("u", "input", unit="m"), "w": Variable("w", "input"),
                      "y": Variable("y", "output", unit="m", depends_on=("u",))})
    s = System("noloop")
    s.add_component(a)
    s.add_fmu("b", fmus["Gain"], parameters={"k": 2.0})
    s.add_fmu("src", fmus["Integrator"], parameters={"x0": 1.0, "u": 0.5})
    s.connect("src.y", "a.u")
    s.connect("a.y", "b.u")
    s.connect("b.y", "a.w")
    assert s.algebraic_loops() == []
    sim = s.build("gauss-seidel")
    assert sim.order.index("a") < sim.order.index("b")
    r = sim.run(stop=0.3, step=0.1)
    np.testing.assert_allclose(r["b.y"][1:], 2 * 2 * (1.0 + 0.5 * r["time"][1:]), atol=1e-14)
