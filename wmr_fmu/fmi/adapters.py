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
