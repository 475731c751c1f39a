"""The FMI-version-independent part of the generated slaves (pythonfmu and pythonfmu3).

A slave keeps the raw FMI values of parameters and inputs, builds the adapter at
the end of initialisation and evaluates outputs lazily (cached until an input
is set or a step is taken). A refused value is logged at error level in the category
``REFUSAL_CATEGORY`` and the error raised: pythonfmu turns the exception into Fatal, and the
status shim of the FMU binary (``wmr_fmu/fmi/shim``), seeing that message in the same call,
returns Error instead.
"""

from __future__ import annotations

import ctypes
import os

from .loader import load_definition

REFUSAL_CATEGORY = "logStatusError"  # SHIM_REFUSAL_CATEGORY in shim/shim.h

def _pin(*objects):
    """One extra reference to each object that is never given back, not even at shutdown.

    They compensate pythonfmu's surplus Py_DECREFs (below); a list of references would be
    released when the interpreter finalises and then free the objects one time too many
    (a crash in the garbage collector at exit).
    """
    for o in objects:
        ctypes.pythonapi.Py_IncRef(ctypes.py_object(o))


def pin_globals(g):
    """Hold one more reference to the slave script's module dict, once per execution.

    pythonfmu's findClass (run by every fmi2Instantiate/fmi3InstantiateCoSimulation)
    executes the script with the module dict as globals and then Py_DECREFs that
    borrowed dict; without this the second instance of an FMU in one process, or
    the garbage collector, crashes.
    """
    _pin(g)


class SlaveCore:
    fmu_name: str = ""
    fmu_definition = None

    def _core_init(self, resources):
        self._def = self.fmu_definition
        if self._def is None:
            self._def = load_definition(os.path.join(resources, "fmus", self.fmu_name, "definition.py"),
                                        self.fmu_name)
        self._raw = {v.name: v.to_raw(v.start) for v in self._def.variables
                     if v.causality in ("parameter", "input")}
        self._adapter = None
        self._cache = None
        self._time = self._def.start_time

    # --- values ------------------------------------------------------------
    def _get(self, var):
        if var.causality in ("parameter", "input"):
            return self._raw[var.name]
        if self._adapter is None:
            return var.to_raw(0.0 if var.type != "Enumeration" else var.items[0])
        if self._cache is None:
            self._cache = self._adapter.outputs(self._inputs())
        return var.to_raw(self._cache[var.name])

    def _set(self, var, value):
        self._raw[var.name] = value
        if var.causality == "input":
            self._cache = None

    def _inputs(self):
        return {v.name: v.to_value(self._raw[v.name]) for v in self._def.inputs}

    # --- lifecycle ---------------------------------------------------------
    def _log_refusal(self, err, status):
        """The message of a refused value, in the category the status shim recognises."""
        self.log(f"{self._def.name}: {err}", status, category=REFUSAL_CATEGORY)

    def _fail(self, err, status):
        self._log_refusal(err, status)
        # pythonfmu's handle_py_exception Py_DECREFs the class, this instance and its log
        # queue, and the instance destructor does it again: keep them alive for good
        self._pin(err)
        raise err

    def _pin(self, err):
        _pin(self, type(self), self.log_queue, err, type(err))

    def _core_exit_init(self, status_error):
        try:
            params = {v.name: v.to_value(self._raw[v.name]) for v in self._def.parameters}
            a = self._def.adapter()
            a.setup(params)
        except ValueError as e:
            self._fail(e, status_error)
        except Exception as e:  # a bug: no refusal message, stays Fatal; the instance survives it
            self._pin(e)
            raise
        self._adapter = a
        self._cache = None

    def _core_do_step(self, t, h, status_error, refuse=None):
        """One step; on bad input either ``refuse(message)`` (returned to the library) or raise."""
        if self._adapter is None:
            err = RuntimeError("doStep called before initialisation ended")
        else:
            try:
                self._cache = self._adapter.do_step(t, h, self._inputs())
                self._time = t + h
                return True
            except ValueError as e:
                err = e
            except Exception as e:
                self._pin(e)
                raise
        if refuse is None:
            self._fail(err, status_error)
        self._log_refusal(err, status_error)
        return refuse()

    def _core_get_state(self):
        return {"raw": dict(self._raw), "time": self._time,
                "adapter": None if self._adapter is None else self._adapter.get_state(),
                "params": None if self._adapter is None else self._adapter.params}

    def _core_set_state(self, state):
        self._raw = dict(state["raw"])
        self._time = state["time"]
        if state["adapter"] is None:
            self._adapter = None
        else:
            if self._adapter is None or self._adapter.params != state["params"]:
                self._adapter = self._def.adapter()
                self._adapter.setup(state["params"])
            self._adapter.set_state(state["adapter"])
        self._cache = None
