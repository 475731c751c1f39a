"""Adapter templates shared by several FMU definitions (no physics: they call wmr_fmu.models).

Copied into every FMU with ``definition.py``; imports only numpy and the models.
"""

from __future__ import annotations

import numpy as np

from .definition import Adapter


class PoseAdapter(Adapter):
    """A kinematic drive with state q = [x, y, phi] (or longer) stepped by ``model.step``.

    Subclasses set ``make_model(params) -> model`` and, for extra outputs,
    ``extra_outputs(inputs) -> dict``. ``model.step(q, *u, T=h, method=...)`` is
    called with the inputs in ``model.inputs`` order, or ``input_names``.
    """

    input_names: tuple[str, ...] | None = None
    q_names = ("x", "y", "phi")
    uses_integrator = True

    def make_model(self, params):
        raise NotImplementedError

    def initial_q(self, params):
        return [params["x0"], params["y0"], params["phi0"]]

    def build(self, params):
        self.model = self.make_model(params)
        self.method = params.get("integrator", "exact")
        return {"q": [float(v) for v in self.initial_q(params)]}

    def _u(self, inputs):
        names = self.input_names or self.model.inputs
        return [inputs[n] for n in names]

    def step_q(self, q, u, h):
        if self.uses_integrator:
            return self.model.step(q, *u, T=h, method=self.method)
        return self.model.step(q, *u, T=h)

    def advance(self, t, h, inputs):
        q = np.asarray(self.state["q"], dtype=float)
        self.state["q"] = [float(v) for v in self.step_q(q, self._u(inputs), h)]

    def extra_outputs(self, inputs):
        return {}

    def compute_outputs(self, inputs):
        y = dict(zip(self.q_names, self.state["q"]))
        y.update({k: float(v) for k, v in self.extra_outputs(inputs).items()})
        return y


class DynamicsAdapter(Adapter):
    """A dynamics model of ``wmr_fmu.models.dynamics``: state vector ``model.state_names``,
    ``model.step(state, *u, T=h)``, outputs from ``model.outputs(state)``.

    Subclasses set ``make_model(params)``; the start state has x0, y0, phi0 (and any
    ``<state>0`` parameter present, e.g. v0, alpha0) and zeros elsewhere.
    """

    def make_model(self, params):
        raise NotImplementedError

    def input_values(self, inputs):
        return [inputs[n] for n in self.model.inputs]

    def build(self, params):
        self.model = self.make_model(params)
        s = np.zeros(len(self.model.state_names))
        for k, name in enumerate(self.model.state_names):
            if f"{name}0" in params:
                s[k] = params[f"{name}0"]
        return {"s": [float(v) for v in s]}

    def advance(self, t, h, inputs):
        s = self.model.step(np.asarray(self.state["s"], dtype=float), *self.input_values(inputs), T=h)
        self.state["s"] = [float(v) for v in s]

    def compute_outputs(self, inputs):
        s = np.asarray(self.state["s"], dtype=float)
        y = dict(zip(self.model.state_names, s))
        y.update(self.model.outputs(s))
        return {v.name: float(y[v.name]) for v in self.definition.outputs}


_ODO_ARRAYS = {"_last": np.uint64, "pose": float, "P": float, "total_counts": np.int64, "path_length": float,
               "v": float, "v_y": float, "omega": float}


def _counts(inputs, names):
    """The counter readings as uint64 (a signed reading as its two's complement, congruent modulo
    2^bits): counters of any width up to 64 bits, whatever mix of signs and sizes."""
    out = []
    for n in names:
        x = inputs[n]
        if isinstance(x, (bool, np.bool_)) or (isinstance(x, (float, np.floating)) and not float(x).is_integer()):
            raise ValueError(f"input {n} must be a whole counter reading, got {x!r}")
        out.append(int(x) % (1 << 64))
    return np.array(out, dtype=np.uint64)


class OdometryAdapter(Adapter):
    """An encoder odometry estimator of ``wmr_fmu.models.odometry`` behind Integer count inputs.

    The counts set at t_k are the readings at t_k: doStep(t_0) latches them, doStep(t_k)
    updates with the increments since t_(k-1) (and the aux signals, e.g. alpha, set at
    t_(k-1), i.e. held over that interval), so the outputs after doStep(t_k) are the
    estimate at t_k. ``count_inputs``: FMU input names in ``model.wheels`` order.
    """

    count_inputs: tuple[str, ...] | None = None

    def make_model(self, params):
        raise NotImplementedError

    def build(self, params):
        self.model = self.make_model(params)
        self.pose0 = [params["x0"], params["y0"], params["phi0"]]
        return {"est": None, "t_last": None, "aux": None}

    def _load(self):
        for k, dt in _ODO_ARRAYS.items():
            v = self.state["est"][k]
            setattr(self.model, k, None if v is None else np.array(v, dtype=dt))

    def _save(self):
        self.state["est"] = {k: None if getattr(self.model, k) is None else np.asarray(getattr(self.model, k)).tolist()
                             for k in _ODO_ARRAYS}

    def advance(self, t, h, inputs):
        names = self.count_inputs or self.model.wheels
        counts = _counts(inputs, names)
        if self.state["est"] is None:
            self.model.reset(counts, pose=np.array(self.pose0))
        else:
            self._load()
            self.model.update(counts, dt=t - self.state["t_last"], **self.state["aux"])
        self.state["t_last"] = t
        self.state["aux"] = {a: inputs[a] for a in self.model.aux}
        self._save()

    def compute_outputs(self, inputs):
        est = self.state["est"]
        if est is None:
            pose, P, speeds = self.pose0, np.zeros((3, 3)), {}
        else:
            pose, P = est["pose"], np.array(est["P"])
            speeds = {k: est[k] for k in ("v", "v_y", "omega") if est[k] is not None}
        y = {"x": pose[0], "y": pose[1], "phi": pose[2], "var_x": P[0][0], "var_y": P[1][1], "var_phi": P[2][2],
             "v": speeds.get("v", 0.0), "v_y": speeds.get("v_y", 0.0), "omega": speeds.get("omega", 0.0)}
        return {v.name: float(y[v.name]) for v in self.definition.outputs}


def odometry_outputs(lateral=False):
    """The outputs of an odometry FMU (with v_y for the holonomic drives)."""
    from .definition import output, pose_outputs
    return [*pose_outputs(),
            output("v", "m/s", "forward speed over the last update"),
            *([output("v_y", "m/s", "lateral speed (left) over the last update")] if lateral else []),
            output("omega", "rad/s", "yaw rate over the last update"),
            output("var_x", "m2", "variance of x"),
            output("var_y", "m2", "variance of y"),
            output("var_phi", "rad2", "variance of phi")]
