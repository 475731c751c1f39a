"""Instances, state and reset through fmpy: two instances and two versions in one process,
state get/set/serialize (DiffDrive in detail, then every FMU), reset for batch reuse."""

from __future__ import annotations

import math

import numpy as np
import pytest

from wmr_fmu import catalog
from wmr_fmu.fmi.host import Instance
from wmr_fmu.fmi.reference import read_reference

NAMES = list(catalog.definition_files())
BOTH = [(n, v) for n in NAMES for v in (2, 3)]


@pytest.mark.parametrize("fmi", (2, 3))
def test_two_instances_and_two_versions_in_one_process_do_not_interfere(built_fmus, fmi):
    d = catalog.get("DiffDrive")
    _, ref = read_reference(d)
    a = Instance(built_fmus["DiffDrive", fmi], name="a")
    b = Instance(built_fmus["DiffDrive", fmi], name="b")
    c = Instance(built_fmus["DiffDrive", 5 - fmi], name="c")
    try:
        a.initialize({}, {"omega_L": 4.0, "omega_R": 4.0})
        b.initialize({"r": 1.0, "L": 1.0}, {"omega_L": 1.0, "omega_R": 2.0})
        c.initialize({}, {"omega_L": 4.0, "omega_R": 4.0})
        for k, (t, h, u) in enumerate(d.schedule()):
            a.set(**u)
            c.set(**u)
            a.step(t, h)
            b.step(0.0 if k == 0 else 1.0, 1.0) if k < 2 else None
            c.step(t, h)
        np.testing.assert_allclose(a.get("x", "y", "phi"), ref[-1][3:6], rtol=0, atol=1e-12)
        np.testing.assert_allclose(c.get("x", "y", "phi"), ref[-1][3:6], rtol=0, atol=1e-12)
        # b: two unit steps of the docs/models.md §3 check case, an arc of radius 1.5 with phi = 2
        np.testing.assert_allclose(b.get("x", "y", "phi"), [1.5 * math.sin(2), 1.5 * (1 - math.cos(2)), 2.0],
                                   atol=1e-12)
    finally:
        for i in (a, b, c):
            i.close()


@pytest.mark.parametrize("fmi", (2, 3))
def test_get_set_and_serialized_state_roll_back_exactly(built_fmus, fmi):
    i = Instance(built_fmus["DiffDrive", fmi])
    f = i.fmu
    get_s, set_s = (f.getFMUstate, f.setFMUstate) if fmi == 2 else (f.getFMUState, f.setFMUState)
    try:
        i.initialize({}, {"omega_L": 2.0, "omega_R": 5.0})
        i.step(0.0, 0.5)
        s = get_s()
        blob = f.serializeFMUstate(s) if fmi == 2 else f.serializeFMUState(s)
        i.step(0.5, 0.5)
        after = i.get("x", "y", "phi")
        i.set(omega_L=-3.0)
        i.step(1.0, 0.3)
        set_s(s)
        assert i.get("omega_L") == [2.0]
        i.step(0.5, 0.5)
        assert i.get("x", "y", "phi") == after
        s2 = f.deSerializeFMUstate(blob) if fmi == 2 else f.deserializeFMUState(blob)
        set_s(s2)
        i.step(0.5, 0.5)
        assert i.get("x", "y", "phi") == after
    finally:
        i.close()


@pytest.mark.parametrize("fmi", (2, 3))
def test_reset_allows_batch_reuse_with_new_parameters(built_fmus, fmi):
    d = catalog.get("DiffDrive")
    _, ref = read_reference(d)
    i = Instance(built_fmus["DiffDrive", fmi])
    try:
        i.initialize({"r": 1.0, "L": 1.0}, {"omega_L": 1.0, "omega_R": 2.0})
        i.step(0.0, 1.0)
        i.fmu.reset()
        assert i.get("r", "L", "omega_L") == [0.05, 0.3, 0.0]
        u0 = d.schedule()[0][2]
        i.initialize({}, u0)
        for t, h, u in d.schedule():
            i.set(**u)
            i.step(t, h)
        np.testing.assert_allclose(i.get("x", "y", "phi", "v", "omega"), ref[-1][3:], rtol=0, atol=1e-12)
    finally:
        i.close()


@pytest.mark.parametrize("name,fmi", BOTH)
def test_every_fmu_rolls_back_through_a_serialized_state(built_fmus, name, fmi):
    """Run half the script, save the state (serialized and back), run on; restore, run on again."""
    d = catalog.get(name)
    sched = d.schedule()
    half = len(sched) // 2
    outs = [v.name for v in d.outputs]
    i = Instance(built_fmus[name, fmi])
    f = i.fmu
    try:
        i.initialize({}, sched[0][2])
        for t, h, u in sched[:half]:
            i.set(**u)
            i.step(t, h)
        s = f.getFMUstate() if fmi == 2 else f.getFMUState()
        blob = f.serializeFMUstate(s) if fmi == 2 else f.serializeFMUState(s)
        s2 = f.deSerializeFMUstate(blob) if fmi == 2 else f.deserializeFMUState(blob)

        def rest():
            rows = []
            for t, h, u in sched[half:]:
                i.set(**u)
                i.step(t, h)
                rows.append(i.get(*outs))
            return rows
        first = rest()
        (f.setFMUstate if fmi == 2 else f.setFMUState)(s2)
        assert rest() == first
    finally:
        i.close()


@pytest.mark.parametrize("fmi", (2, 3))
def test_all_fmus_at_once_interleaved_match_their_references(built_fmus, fmi):
    """Every FMU of the catalog instantiated in one process, stepped in turn: no interference."""
    runs = {}
    try:
        for name in NAMES:
            d = catalog.get(name)
            inst = Instance(built_fmus[name, fmi], name=f"all_{name}")
            sched = d.schedule()
            inst.initialize({}, sched[0][2])
            runs[name] = (d, inst, sched, [inst.get(*[o.name for o in d.outputs])])
        for k in range(max(len(r[2]) for r in runs.values())):
            for name, (d, inst, sched, rows) in runs.items():
                if k < len(sched):
                    t, h, u = sched[k]
                    inst.set(**u)
                    inst.step(t, h)
                    rows.append(inst.get(*[o.name for o in d.outputs]))
        for name, (d, inst, sched, rows) in runs.items():
            _, ref = read_reference(d, fmi=fmi)
            np.testing.assert_allclose(np.array(rows, dtype=float),
                                       np.array(ref, dtype=float)[:, 1 + len(d.inputs):], rtol=0, atol=1e-12,
                                       err_msg=name)
    finally:
        for d, inst, sched, rows in runs.values():
            inst.close()
