"""Motion constraints: A·S, Lie brackets, accessibility rank, classification (docs/models.md §9).

A vector field is a callable f(q) -> q-shaped array; q has shape (..., n) and
every function broadcasts over the leading batch dimensions. Jacobians are
(..., n, n) with J[..., i, j] = ∂f_i/∂q_j.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from . import _checks
from .integrate import unicycle_step

_STENCIL = ((-2, 1.0), (-1, -8.0), (1, 8.0), (2, -1.0))  # f'(x) ≈ Σ c f(x + k h) / (12 h)


def jacobian(f, q, h=1e-3):
    """Numerical Jacobian of f at q by 4th-order central differences, shape (..., n, n).

    The step is h·max(1, |q_j|) per coordinate; the truncation error is O(h⁴) and the
    round-off O(eps/h), so brackets of brackets stay accurate.
    """
    q = np.asarray(q, dtype=float)
    n = q.shape[-1]
    cols = []
    for j in range(n):
        hj = h * np.maximum(1.0, np.abs(q[..., j]))
        acc = 0.0
        for k, c in _STENCIL:
            qk = q.copy()
            qk[..., j] = q[..., j] + k * hj
            acc = acc + c * np.asarray(f(qk), dtype=float)
        cols.append(acc / (12.0 * hj[..., None]))
    return np.stack(cols, -1)


def lie_bracket(f, g, q, jac=None):
    """[f, g](q) = (∂g/∂q) f − (∂f/∂q) g, shape (..., n).

    jac: None (numerical Jacobians of both fields) or a pair (J_f, J_g) of callables
    q -> (..., n, n) with the analytic Jacobians; either entry may be None.
    """
    q = np.asarray(q, dtype=float)
    J_f, J_g = (None, None) if jac is None else jac
    Jf = J_f(q) if J_f is not None else jacobian(f, q)
    Jg = J_g(q) if J_g is not None else jacobian(g, q)
    fq, gq = np.asarray(f(q), dtype=float), np.asarray(g(q), dtype=float)
    return np.einsum("...ij,...j->...i", Jg, fq) - np.einsum("...ij,...j->...i", Jf, gq)


def bracket_field(f, g):
    """The vector field q -> [f, g](q) (numerical Jacobians), for repeated brackets."""
    return lambda q: lie_bracket(f, g, q)


def check_AS(A, S, q):
    """max |A(q) S(q)| over the batch: 0 up to round-off when S spans A's null space.

    A, S: callables of q (e.g. a model's ``A``, ``S``) or arrays (..., m, n), (..., n, k).
    """
    q = np.asarray(q, dtype=float)
    A_ = np.asarray(A(q) if callable(A) else A, dtype=float)
    S_ = np.asarray(S(q) if callable(S) else S, dtype=float)
    if A_.shape[-1] != S_.shape[-2]:
        raise ValueError(f"A has {A_.shape[-1]} columns but S has {S_.shape[-2]} rows")
    P = A_ @ S_
    return float(np.max(np.abs(P))) if P.size else 0.0


def _rank(M, tol):
    s = np.linalg.svd(M, compute_uv=False)
    return np.sum(s > tol * np.maximum(1.0, s[..., :1]), axis=-1)


def accessibility_rank(vector_fields, q, depth=None, tol=1e-7):
    """Rank of span{f_i, [f_i, f_j], [f_i, [f_j, f_k]], ...} at q (SVD rank, relative tol).

    Brackets are taken up to ``depth`` nestings (default n - 1); the growth stops
    early once the rank is n or a level adds nothing (the distribution is then
    involutive). Returns an int, or an int array for a batch of states.
    """
    q = np.asarray(q, dtype=float)
    n = q.shape[-1]
    depth = n - 1 if depth is None else _checks.integer("depth", depth, lo=0)
    base = list(vector_fields)
    if not base:
        raise ValueError("vector_fields must hold at least one field")
    vecs = [np.asarray(f(q), dtype=float) for f in base]
    rank = _rank(np.stack(vecs, -1), tol)
    k = len(base)
    level = [bracket_field(base[i], base[j]) for i in range(k) for j in range(i + 1, k)]
    for _ in range(depth):
        if np.all(rank >= n) or not level:
            break
        vecs += [np.asarray(g(q), dtype=float) for g in level]
        grown = _rank(np.stack(vecs, -1), tol)
        if np.all(grown == rank):
            break
        rank = grown
        level = [bracket_field(f, g) for f in base for g in level]
    return int(rank) if np.ndim(rank) == 0 else rank


class Classification(NamedTuple):
    kind: str            # "holonomic" (no nonholonomic constraint) or "nonholonomic"
    dof: int             # accessibility rank: dimension of the reachable configurations
    mobility: int        # rank S: instantaneous degrees of freedom
    n_holonomic: int     # constraints that integrate to f(q) = 0
    n_nonholonomic: int  # constraints that do not


def classify(model, q, depth=None, tol=1e-7):
    """Classify the velocity constraints of a model (anything with ``S(q)``, or S itself) at q.

    With n states, rank S = m and accessibility rank r: there are n - m constraints,
    n - r of them holonomic and r - m nonholonomic; r is the number of DOF.
    """
    S = model.S if hasattr(model, "S") else model
    q = np.asarray(q, dtype=float)
    if q.ndim != 1:
        raise ValueError(f"q must be one state of shape (n,), got shape {q.shape}")
    S_q = np.asarray(S(q), dtype=float)
    if S_q.shape[-2] != q.shape[-1]:
        raise ValueError(f"S(q) has {S_q.shape[-2]} rows but q has {q.shape[-1]} entries")
    fields = [lambda x, i=i: np.asarray(S(x), dtype=float)[..., :, i] for i in range(S_q.shape[-1])]
    m = int(_rank(S_q, tol))
    r = accessibility_rank(fields, q, depth, tol)
    n = q.shape[-1]
    return Classification("holonomic" if r == m else "nonholonomic", r, m, n - r, r - m)


def parallel_parking(eps, q0=(0.0, 0.0, 0.0)):
    """Pose q4 after moving a diff drive along s1, s2, -s1, -s2 for eps each (exact steps).

    From q0 = 0 this is [eps (1 - cos eps), -eps sin eps, 0] ≈ [eps³/2, -eps², 0]
    = eps² [s1, s2](0) + O(eps³): the bracket direction, which no single input gives.
    eps and q0 broadcast (q0 shape (..., 3)).
    """
    eps = _checks.finite("eps", eps)
    q = np.asarray(q0, dtype=float)
    if q.shape[-1:] != (3,):
        raise ValueError(f"q0 must have shape (..., 3), got {q.shape}")
    z = np.zeros_like(np.asarray(eps, dtype=float))
    for ds, dphi in ((eps, z), (z, eps), (-np.asarray(eps), z), (z, -np.asarray(eps))):
        q = unicycle_step(q, ds, dphi, "exact")
    return q
