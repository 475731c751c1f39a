"""The FMI-version-independent part of the generated slaves (pythonfmu and pythonfmu3).

A slave keeps the raw FMI values of parameters and inputs, builds the adapter at
the end of initialisation and evaluates outputs lazily (cached until an input
is set or a step is taken). A refused value is logged at error level in the category
``REFUSAL_CATEGORY`` and the error raised: pythonfmu turns the exception into Fatal, and the
status shim of the FMU binary (``wmr_fmu/fmi/shim``), seeing that message in the same call,
returns Error instead.

Like the native FMUs, a slave follows the FMI state machine (``_mode``): a call in the wrong
state, a fixed parameter set after initialisation, a step from a non-finite time, outputs that
are not finite (extreme but accepted values) and a state that is not finite or whose parameters
the model refuses are refused the same way. After non-finite outputs the instance is in error
mode until it is reset.
"""

from __future__ import annotations

import ctypes
import math
import os

from .loader import load_definition

REFUSAL_CATEGORY = "logStatusError"  # SHIM_REFUSAL_CATEGORY in shim/shim.h

_WHERE = {"instantiated": "before enterInitializationMode", "init": "in initialization mode",
          "step": "after exitInitializationMode", "terminated": "after terminate",
          "error": "after an error (reset the instance first)"}


def _non_finite(value, path=""):
    """The path of the first float in ``value`` (nested dicts/lists) that is not finite, or None."""
    if isinstance(value, float):
        return None if math.isfinite(value) else path
    if isinstance(value, dict):
        items = value.items()
    elif isinstance(value, (list, tuple)):
        items = enumerate(value)
    else:
        return None
    for k, v in items:
        bad = _non_finite(v, f"{path}[{k!r}]")
        if bad is not None:
            return bad
    return None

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
        self._mode = "instantiated"

    # --- values ------------------------------------------------------------
    def _get(self, var):
        if var.causality in ("parameter", "input"):
            return self._raw[var.name]
        if self._adapter is None:
            if self._mode == "init":
                return var.to_raw(self._core_init_output(var))
            return var.to_raw(0.0 if var.type != "Enumeration" else var.items[0])
        if self._mode == "error":
            self._fail(RuntimeError(f"get {var.name}: the outputs are not finite after the failed step "
                                    f"(reset the instance)"), self._status_error)
        if self._cache is None:
            try:
                self._cache = self._adapter.outputs(self._inputs())
            except (ValueError, ArithmeticError) as e:
                self._fail(self._numerical(e, f"the outputs at t={self._time!r}"), self._status_error)
        value = self._cache[var.name]
        if isinstance(value, float) and not math.isfinite(value):
            self._fail(ValueError(f"output {var.name} is not finite ({value!r}) at t={self._time!r}: "
                                  f"the parameters or inputs are too extreme for the model"), self._status_error)
        if var.type == "UInt64" and self._fmi == 2:
            return self._fmi2_counter(var, value)
        return var.to_raw(value)

    _fmi = 3

    def _fmi2_counter(self, var, register):
        """A counter output in FMI 2: the register's signed reading, an Integer or (wide_counters) a Real."""
        from .definition import fmi2_counter

        n = fmi2_counter(register, self._raw[var.width])
        return float(n) if var.fmi2_type == "Real" else n

    def _set(self, var, value):
        if var.causality == "parameter" and self._mode not in ("instantiated", "init"):
            self._fail(RuntimeError(f"{var.name} is a fixed parameter and cannot be set {_WHERE[self._mode]}"),
                       self._status_error)
        self._raw[var.name] = value
        self._init_cache = None
        if var.causality == "input":
            self._cache = None

    def _core_init_output(self, var):
        """An output in initialisation mode: what exitInitializationMode would give from the
        current parameters and inputs, on a throw-away adapter (the instance keeps no trace);
        cached until a parameter or input is set. Refused values fail as exitInitializationMode."""
        y = getattr(self, "_init_cache", None)
        if y is None:
            try:
                a = self._def.adapter()
                a.setup({v.name: v.to_value(self._raw[v.name]) for v in self._def.parameters})
                u = self._inputs()
                bad = next((k for k, v in u.items() if isinstance(v, float) and not math.isfinite(v)), None)
                if bad is not None:
                    raise ValueError(f"input {bad} is not finite ({u[bad]!r}) at t={self._time!r}")
                y = a.outputs(u)
                self._check_outputs(y, "at the end of initialisation")
            except (ValueError, ArithmeticError) as e:
                self._fail(self._numerical(e, "initialisation"), self._status_error)
            self._init_cache = y
        return y[var.name]

    def _inputs(self):
        return {v.name: v.to_value(self._raw[v.name]) for v in self._def.inputs}

    def _check_outputs(self, y, when):
        """ValueError naming the first output of ``y`` that is not finite."""
        for v in self._def.outputs:
            value = y.get(v.name)
            if isinstance(value, float) and not math.isfinite(value):
                raise ValueError(f"output {v.name} is not finite ({value!r}) {when}: "
                                 f"the parameters or inputs are too extreme for the model")

    @staticmethod
    def _numerical(err, what):
        """A ValueError as is; an arithmetic error of the model (overflow, division by an
        underflowed value) as a ValueError that says where it happened."""
        if isinstance(err, ValueError) and str(err) != "math domain error":   # math.sin(inf), ...
            return err
        return ValueError(f"{what} failed numerically ({type(err).__name__}: {err}): "
                          f"the parameters or inputs are too extreme for the model")

    def _require(self, call, *modes):
        """Refuse ``call`` unless the instance is in one of ``modes``."""
        if self._mode not in modes:
            self._fail(RuntimeError(f"{call} is not allowed {_WHERE[self._mode]}"), self._status_error)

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

    def _core_enter_init(self):
        self._require("enterInitializationMode", "instantiated")
        self._mode = "init"

    def _core_terminate(self):
        self._mode = "terminated"

    def _core_exit_init(self, status_error):
        self._require("exitInitializationMode", "init")
        try:
            params = {v.name: v.to_value(self._raw[v.name]) for v in self._def.parameters}
            a = self._def.adapter()
            a.setup(params)
            u = self._inputs()
            bad = next((k for k, v in u.items() if isinstance(v, float) and not math.isfinite(v)), None)
            if bad is not None:
                raise ValueError(f"input {bad} is not finite ({u[bad]!r}) at t={self._time!r}")
            y = a.outputs(u)
            self._check_outputs(y, "at the end of initialisation")
        except (ValueError, ArithmeticError) as e:
            self._fail(self._numerical(e, "initialisation"), status_error)
        except Exception as e:  # a bug: no refusal message, stays Fatal; the instance survives it
            self._pin(e)
            raise
        self._adapter = a
        self._cache = y
        self._mode = "step"

    def _core_do_step(self, t, h, status_error, refuse=None):
        """One step; on bad input either ``refuse(message)`` (returned to the library) or raise."""
        if self._mode != "step":
            err = RuntimeError(f"doStep is not allowed {_WHERE[self._mode]}")
        elif not math.isfinite(t):
            err = ValueError(f"currentCommunicationPoint must be finite, got {t!r}")
        else:
            try:
                y = self._adapter.do_step(t, h, self._inputs())
                self._time = t + h
                self._cache = y
                try:
                    self._check_outputs(y, f"after the step from t={t!r} by h={h!r}")
                    return True
                except ValueError as e:
                    err = e
                    self._mode = "error"
            except (ValueError, ArithmeticError) as e:
                err = self._numerical(e, f"the step from t={t!r} by h={h!r}")
            except Exception as e:
                self._pin(e)
                raise
        if refuse is None:
            self._fail(err, status_error)
        self._log_refusal(err, status_error)
        return refuse()

    def _core_get_state(self):
        return {"raw": dict(self._raw), "time": self._time, "mode": self._mode,
                "adapter": None if self._adapter is None else self._adapter.get_state(),
                "params": None if self._adapter is None else self._adapter.params}

    def _core_set_state(self, state):
        try:
            self._check_state(state)
            adapter = self._adapter
            if state["adapter"] is None:
                adapter = None
            elif adapter is None or adapter.params != state["params"]:
                adapter = self._def.adapter()
                adapter.setup(state["params"])
            if adapter is not None:
                adapter.set_state(state["adapter"])
        except (ValueError, ArithmeticError) as e:
            self._fail(self._numerical(e, "setFMUState"), self._status_error)
        self._raw = dict(state["raw"])
        self._init_cache = None
        self._time = state["time"]
        self._adapter = adapter
        self._mode = state.get("mode", "instantiated" if adapter is None else "step")
        self._cache = None

    def _check_state(self, state):
        """ValueError unless ``state`` is a state of this model with finite values throughout."""
        if not (isinstance(state, dict) and {"raw", "time", "adapter", "params"} <= state.keys()
                and isinstance(state["raw"], dict)
                and set(state["raw"]) == set(self._raw) and state.get("mode", "step") in _WHERE):
            raise ValueError("setFMUState: not a state of this model")
        for key in ("raw", "time", "adapter", "params"):
            bad = _non_finite(state[key], key)
            if bad is not None:
                raise ValueError(f"setFMUState: the state's {bad} is not finite")
        if not isinstance(state["time"], (int, float)):
            raise ValueError(f"setFMUState: the state's time must be a number, got {state['time']!r}")
        for v in self._def.variables:
            if v.name in state["raw"]:
                v.to_value(state["raw"][v.name])
