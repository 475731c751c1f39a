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
