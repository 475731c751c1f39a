"""co_sim's initialisation: at t = start every connected input equals its source's output
(factor/offset applied), as FMI importers (libcosim) make it, for native, Python and mixed systems."""

import numpy as np
import pytest

from co_sim.component import Component, Variable
from co_sim.system import System
from wmr_fmu.apps import demo
from wmr_fmu.native.build import build_native

INPUTS = ("pi_L.omega_ref", "pi_L.omega_meas", "pi_R.omega_ref", "pi_R.omega_meas", "motor_L.u",
          "motor_L.omega_w", "robot.tau_L", "robot.tau_R", "enc_L.theta", "odo_exact.count_L")


@pytest.fixture(scope="module")
def native():
    paths = build_native(list(demo.FMU_NAMES), (2, 3))
    return {(p.stem, int(p.parent.name[-1])): p for p in paths}


def reference(fmus, fmi, python=()):
    """The reference system, the FMUs named in ``python`` from the pythonfmu catalog."""
    native, built = fmus
    paths = {n: (built[n, fmi] if n in python else native[n, fmi]) for n in demo.FMU_NAMES}
    s = demo.reference_system(paths)
    src_of = {dst: src for src, dst in s.connections}
    s.record(*dict.fromkeys([*s.recorded, *INPUTS, *(src_of[i] for i in INPUTS)]))
    return s


def pi_law(res, side, row=0):
    """u = K_p (omega_ref - omega_meas) + z, z = 0 at t = 0, clipped to [u_min, u_max] [V]."""
    e = res[f"pi_{side}.omega_ref"][row] - res[f"pi_{side}.omega_meas"][row]
    return float(np.clip(demo.PI["K_p"] * e, demo.PI["u_min"], demo.PI["u_max"]))


def assert_consistent(s, res):
    src_of = {dst: src for src, dst in s.connections}
    for dst in INPUTS:
        src = src_of[dst]
        f, o = s.transforms.get(dst, (1.0, 0.0))
        assert res[dst][0] == f * res[src][0] + o, (dst, src)
    for side in "LR":
        assert res[f"pi_{side}.u"][0] == pytest.approx(pi_law(res, side), abs=1e-12)


@pytest.mark.parametrize("fmi", (2, 3))
@pytest.mark.parametrize("python", [(), demo.FMU_NAMES, ("WheelSpeedPI", "Trajectory")],
                         ids=["native", "python", "mixed"])
def test_default_t0_row_is_consistent(native, built_fmus, fmi, python):
    s = reference((native, built_fmus), fmi, python)
    res = s.run(stop=0.05, step=1e-3)
    assert res.flags == []
    assert_consistent(s, res)
    # the circle's wheel speeds reach the PIs at t = 0
    assert res["pi_L.omega_ref"][0] == pytest.approx(8.5, abs=1e-12)
    assert res["pi_L.u"][0] == pytest.approx(8.5, abs=1e-12)
    assert res["pi_R.u"][0] == pytest.approx(11.5, abs=1e-12)


@pytest.mark.parametrize("fmi", (2, 3))
def test_old_initialisation_is_kept_as_none(native, built_fmus, fmi):
    s = reference((native, built_fmus), fmi)
    old = s.run(stop=0.05, step=1e-3, init_exchange="none")
    # every instance on its own start values: the PIs saw omega_ref = 0, u(0) = 0
    # while the trajectory's output is 8.5 rad/s: not a consistent state
    assert old["pi_L.omega_ref"][0] == 0.0 and old["pi_L.u"][0] == 0.0
    assert old["traj.omega_L_ref"][0] == pytest.approx(8.5, abs=1e-12)
    new = s.run(stop=0.05, step=1e-3)
    assert abs(new["motor_L.tau"][1] - old["motor_L.tau"][1]) > 0.1    # the first step's voltage differs
    assert s.run(stop=0.05, step=1e-3, init_exchange=True)["pi_L.u"][0] == new["pi_L.u"][0]


@pytest.mark.parametrize("fmi", (2, 3))
def test_native_default_equals_propagate_in_the_kernel_and_the_python_loop(native, fmi, monkeypatch):
    # the container's initialisation (docs/export.md) reaches the same consistent t = 0 state
    from co_sim import kernel
    s = demo.reference_system({n: native[n, fmi] for n in demo.FMU_NAMES}, odo_rate=1)
    b = s.run(stop=0.2, step=1e-3, init_exchange="propagate")
    flags = ("0", "1") if kernel.library() is not None else ("0",)
    for flag in flags:
        monkeypatch.setenv("CO_SIM_KERNEL", flag)
        sim = s.build()
        a = sim.run(stop=0.2, step=1e-3)
        assert sim.kernel_used == (flag == "1")
        np.testing.assert_array_equal(a.values[:a.n_rows], b.values[:b.n_rows])
    assert b["pi_R.u"][0] == pytest.approx(11.5, abs=1e-12)


class Affine(Component):
    """y = k u + b, evaluated when the input is set (an algebraic element with no state)."""

    def __init__(self, name, k, b):
        self.name, self.k, self.b = name, k, b
        self.variables = {"u": Variable("u", "input"), "y": Variable("y", "output", depends_on=("u",))}

    def set_inputs(self, values):
        super().set_inputs(values)
        self.set_output("y", self.k * self.input("u") + self.b)

    def do_step(self, t, h):
        self.set_output("y", self.k * self.input("u") + self.b)


def loop(ka, ba, kb, bb, factor=1.0, offset=0.0):
    s = System("loop")
    s.add_component(Affine("a", ka, ba))
    s.add_component(Affine("b", kb, bb))
    s.connect("a.y", "b.u", factor=factor, offset=offset)
    s.connect("b.y", "a.u")
    s.record("a.y", "b.y")
    return s


def test_algebraic_loop_is_iterated_to_its_fixed_point_at_t0():
    ka, ba, kb, bb, f, o = 0.5, 1.0, -0.3, 0.25, 2.0, 0.1
    res = loop(ka, ba, kb, bb, f, o).run(stop=0.1, step=0.1, loop_tol=1e-14)
    # y_a = ka (kb (f y_a + o) + bb) + ba
    ya = (ka * (kb * o + bb) + ba) / (1 - ka * kb * f)
    assert res["a.y"][0] == pytest.approx(ya, rel=1e-12)
    assert res["b.y"][0] == pytest.approx(kb * (f * ya + o) + bb, rel=1e-12)
    assert res.flags == []


def test_diverging_loop_at_t0_is_flagged_and_warned():
    with pytest.warns(RuntimeWarning, match=r"initialisation in initialisation mode: the loop a -> b did not "
                                            r"converge at t = 0 s within 7 sweeps"):
        res = loop(2.0, 1.0, 1.5, 0.0).run(stop=0.1, step=0.1, loop_max_iter=7)
    assert len(res.flags) == 1 and "not consistent" in res.flags[0]


def test_init_exchange_refuses_unknown_values(native):
    s = demo.reference_system({n: native[n, 2] for n in demo.FMU_NAMES})
    with pytest.raises(ValueError, match=r"init_exchange must be one of 'consistent', 'none', 'propagate' or "
                                         r"False, got 'sweep'"):
        s.run(stop=1e-3, step=1e-3, init_exchange="sweep")


def test_libcosim_on_the_native_reference_system_equals_co_sims_default(native, tmp_path):
    # libcosim sets connected inputs from outputs in initialisation mode (and the native FMUs
    # answer there): its result is co_sim's default, not the old "none"
    pytest.importorskip("libcosimpy")
    from co_sim.reference import run_libcosim
    from co_sim.ssp import export_ssp
    step, stop = 1e-3, 0.3
    s = demo.reference_system({n: native[n, 2] for n in demo.FMU_NAMES})
    ours = s.run(stop=stop, step=step)
    old = s.run(stop=stop, step=step, init_exchange="none")
    ssp = export_ssp(s, tmp_path / "reference.ssp", step=step, stop=stop)
    # libcosim cannot set FMI 2 Enumerations: only odo_exact (the default integrator) compares
    signals = [n for n in ours.names if not n.startswith(("odo_euler.", "odo_rk2."))]
    t, lc, _ = run_libcosim(ssp, stop, step, signals)
    dev, dev_old = 0.0, 0.0
    for sig in signals:
        rows = np.rint(t[sig] / step).astype(int)
        assert len(rows) >= stop / step / demo.ODO_RATE - 1
        dev = max(dev, float(np.max(np.abs(lc[sig] - ours[sig][rows]))))
        dev_old = max(dev_old, float(np.max(np.abs(lc[sig] - old[sig][rows]))))
    assert dev <= 1e-9
    assert dev_old > 1.0    # the first step's motor torque under the old initialisation


@pytest.mark.parametrize("fmi", (2, 3))
def test_invalid_parameter_fails_in_initialisation_mode_naming_instance_time_and_reason(native, fmi):
    from co_sim.component import StepFailed
    s = demo.reference_system({n: native[n, fmi] for n in demo.FMU_NAMES})
    s.set_parameters("motor_L", {"R_a": -1.0})
    with pytest.raises(StepFailed, match=r"(?s)instance 'motor_L' failed its step at t = 0 s: in initialisation "
                                         r"mode, getting outputs returned status 3.*R_a must be > 0, got -1") as e:
        s.run(stop=0.01, step=1e-3)
    assert e.value.instance == "motor_L" and e.value.time == 0.0
    # the message is in motor_L's log only (fmpy's FMI 2 logger proxy is shared by all instances)
    assert [n for n, i in s.instances.items() if "R_a must be" in i.component.log()] == ["motor_L"]


@pytest.mark.parametrize("fmi", (2, 3))
def test_python_fmu_getters_in_initialisation_mode_leave_no_trace(built_fmus, fmi):
    from co_sim.component import StepFailed
    from co_sim.fmu import FmuComponent

    def pi(stay):
        c = FmuComponent("pi", built_fmus["WheelSpeedPI", fmi])
        c.set_parameters(demo.PI)
        c.bind(["omega_ref", "omega_meas"], ["u"])
        c.setup(0.0, 1.0, stay_in_init=stay)
        return c
    a = pi(True)
    try:
        a.set_inputs(np.array([3.0, 1.0]))
        assert a.get_outputs()[0] == demo.PI["K_p"] * 2.0        # from the current inputs
        a.set_inputs(np.array([5.0, 0.5]))
        assert a.get_outputs()[0] == demo.PI["K_p"] * 4.5        # recomputed after a set
        a.exit_initialisation()
        assert a.get_outputs()[0] == demo.PI["K_p"] * 4.5
        a.do_step(0.0, 0.01)
        b = pi(False)                                             # never asked in initialisation mode
        try:
            b.set_inputs(np.array([5.0, 0.5]))
            b.do_step(0.0, 0.01)
            assert a.get_outputs()[0] == b.get_outputs()[0] != demo.PI["K_p"] * 4.5  # same state: the integral
        finally:
            b.terminate()
    finally:
        a.terminate()
    m = FmuComponent("motor", built_fmus["DCMotor", fmi])
    m.set_parameters({**demo.MOTOR, "R_a": -1.0})
    m.bind(["u", "omega_w"], ["tau"])
    m.setup(0.0, 1.0, stay_in_init=True)
    try:
        with pytest.raises(StepFailed, match=r"(?s)getting outputs returned status 3.*R_a"):
            m.get_outputs()
    finally:
        m.terminate()
