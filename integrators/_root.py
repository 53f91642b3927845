"""Newton's method for a nonlinear equation R(x, args) = 0, differentiable by the implicit-function theorem.

The static problems of the package (a beam's equilibrium, a ROM's static response, a trim) share one
solver: Newton, optionally damped by backtracking over fixed step lengths so the residual never grows,
run on frozen ``args`` inside a ``lax.while_loop``.  Derivatives never flow through the iterations:
the returned value is one last Newton update, x* - J^-1 R(x*, args), made at the frozen iterate and
Jacobian with the live ``args``; its derivative is the implicit-function theorem's -J^-1 dR/dargs (in
forward and reverse mode) and its value is x* to within the tolerance.  The implicit steps of the
time-stepping solvers follow the same rule (:mod:`integrators._newton`).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float, Int

from ._results import RESULTS

_NORMS = {"l2": jnp.linalg.norm, "max": lambda r: jnp.max(jnp.abs(r))}


class RootSolution(eqx.Module):
    """What :func:`newton_root` returns.

    ``value``: the root (differentiable w.r.t. ``args``); ``jacobian``: dR/dx at the last iterate;
    ``iterations``: Newton updates made; ``residual``: norm of R at the last iterate (before the final
    implicit update); ``result``: :class:`RESULTS` (``successful`` when the residual met ``tol``).
    """

    value: Float[Array, " n"]
    jacobian: Float[Array, "n n"]
    iterations: Int[Array, ""]
    residual: Float[Array, ""]
    result: RESULTS

    @property
    def converged(self):
        return self.result == RESULTS.successful


def _residual_and_jacobian_by_jacfwd(fn):
    def both(x, args):
        def with_value(y):
            r = fn(y, args)
            return r, r

        jac, r = jax.jacfwd(with_value, has_aux=True)(x)
        return r, jac

    return both


def newton_root(
    fn: Callable[[Any, Any], Any],
    x0,
    args,
    *,
    tol,
    max_steps: int,
    residual_and_jacobian: Callable[[Any, Any], tuple] | None = None,
    norm: str = "l2",
    step_lengths: Sequence[float] | np.ndarray | None = None,
) -> RootSolution:
    """Solve ``fn(x, args) = 0`` for x (a vector) from ``x0``.

    ``tol``: the iteration stops once the ``norm`` ("l2" or "max") of ``fn(x, args)`` is <= tol (absolute;
    callers scale it).
    ``residual_and_jacobian(x, args) -> (R, dR/dx)``: when the Jacobian has a closed form (default:
    forward-mode autodiff of ``fn``).  ``step_lengths``: damping, e.g. 1, 1/2, 1/4, ...: each update
    takes the first length whose residual is smaller than the current one and the iteration stops
    (``RESULTS.root_stalled``) when none is; ``None``: plain Newton.  ``x0`` gets no derivative.
    """
    if norm not in _NORMS:
        raise ValueError(f"norm must be one of {sorted(_NORMS)}, got {norm!r}")
    norm_fn = _NORMS[norm]
    fj = residual_and_jacobian or _residual_and_jacobian_by_jacfwd(fn)
    frozen = jax.tree.map(lambda a: jax.lax.stop_gradient(a) if eqx.is_array(a) else a, args)
    tol = jax.lax.stop_gradient(tol)
    x0 = jax.lax.stop_gradient(jnp.asarray(x0))
    r0, j0 = fj(x0, frozen)
    lengths = None if step_lengths is None else jnp.asarray(np.asarray(step_lengths, float), x0.dtype)

    def cond(state):
        _, r, _, it, stalled = state
        return (it < max_steps) & (norm_fn(r) > tol) & ~stalled

    def body(state):
        x, r, jac, it, _ = state
        dx = jnp.linalg.solve(jac, r)
        if lengths is None:
            x_new, stalled = x - dx, jnp.asarray(False)
        else:
            trial = jax.vmap(lambda s: norm_fn(fn(x - s * dx, frozen)))(lengths)
            better = jnp.where(jnp.isfinite(trial), trial, jnp.inf) < norm_fn(r)
            stalled = ~jnp.any(better)
            x_new = jnp.where(stalled, x, x - lengths[jnp.argmax(better)] * dx)
        r_new, jac_new = fj(x_new, frozen)
        return x_new, r_new, jac_new, it + jnp.where(stalled, 0, 1), stalled

    x, r, jac, it, stalled = jax.lax.while_loop(cond, body, (x0, r0, j0, jnp.asarray(0), jnp.asarray(False)))
    res = norm_fn(r)
    ok = res <= tol
    result = RESULTS.where(ok, RESULTS.successful,
                           RESULTS.where(stalled, RESULTS.root_stalled, RESULTS.root_not_converged))
    # implicit-function update at the frozen x and J with the live args; a failed solve keeps its
    # iterate (the update would undo the damping) but still gets the implicit derivative
    dx = jnp.linalg.solve(jac, fn(x, args))
    value = x - jnp.where(ok, dx, dx - jax.lax.stop_gradient(dx))
    return RootSolution(value, jac, it, res, result)
