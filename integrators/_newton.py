"""The Newton iteration of an implicit step, shared by every implicit solver.

A step's unknowns x (leading axis: the unknowns, trailing axes: independent cases) solve R(x; p) = 0.
The iteration has a fast path that a smooth response takes on every step -- linearise at the
predictor, one update, then one more update whose size is the convergence test -- and only the
cases that fail the test continue with full Newton (a Jacobian per update), inside a
``lax.while_loop`` that runs while any case is active.  Derivatives never flow through the
iterations: the last update (``implicit_update``) is made at a frozen iterate and linearisation,
and its derivative is the implicit-function theorem's, -J^-1 dR/dp with J the Jacobian at the
update's own output (the solution; a custom JVP, see :func:`_last_update`).  The undifferentiated
run never evaluates that Jacobian.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp
from jax.ad_checkpoint import checkpoint_name

from ._tree import stop_array_gradients


def solve_with_fast_path(
    linearise: Callable[[Any, Any], Any],
    update: Callable[[Any, Any, Any], Any],
    implicit_update: Callable[[Any, Any, Any], tuple],
    guess,
    params,
    *,
    small: Callable[[Any, Any], Any],
    max_iterations: int,
    batch: tuple[int, ...],
    fast_iterations: int = 1,
    checkpoint_names: tuple[str, str] | None = None,
):
    """Newton from ``guess``; returns (x, iterations, converged, residual, *extras) per case.

    ``params``: everything R depends on besides x (the pytree the step is differentiated in).
    ``linearise(x, params)``: what an update needs at x (a Jacobian, with the residual if it comes
    along); ``update(x, lin, params)``: the Newton update dx (x -> x - dx) with that linearisation;
    both are only called with ``params`` frozen.  ``implicit_update(x, lin, params) -> (x1,
    converged, residual, *extras)``: the last update, whose size is the convergence test; it is
    differentiated in ``params`` only, with x and lin replaced by x1 and its linearisation (see
    :func:`_last_update`).  None of the three may close over a differentiated value: such a value
    belongs in ``params``.  ``small(dx, x)``: the per-case convergence test of the full iterations.
    ``fast_iterations`` is the count the fast path reports (the number of updates it makes that
    the caller counts).  ``checkpoint_names`` (jacobian, solution) tags the values a
    rematerialising reverse pass should keep (the solution and the linearisation there).
    """
    frozen = stop_array_gradients(params)
    guess = jax.lax.stop_gradient(guess)
    lin_g = linearise(guess, frozen)
    x_a = guess - update(guess, lin_g, frozen)
    # closure-converted: what the functions close over (constants, frozen settings) becomes their inputs, as
    # a custom JVP's rule, traced apart from the step, must not close over the step's tracers
    fns = (eqx.filter_closure_convert(implicit_update, x_a, lin_g, params),
           eqx.filter_closure_convert(linearise, x_a, frozen))
    fast_out = _last_update(x_a, lin_g, params, *fns, names=checkpoint_names)
    converged = fast_out[1]

    def more_newton(_):
        def cond(carry):
            _, _, it, done = carry
            return jnp.any((it < max_iterations) & ~done)

        def body(carry):
            x, lin_prev, it, done = carry
            lin = linearise(x, frozen)
            dx = update(x, lin, frozen)
            active = (it < max_iterations) & ~done
            x_new = x - dx
            # finished cases keep their iterate and linearisation (as vmap would)
            lin_kept = jax.tree.map(lambda a, b: jnp.where(active, a, b), lin, lin_prev)
            return (jnp.where(active, x_new, x), lin_kept, it + active, done | (active & small(dx, x_new)))

        start = jax.lax.stop_gradient(fast_out[0])
        x_star, lin_star, its, done = jax.lax.while_loop(
            cond, body, (start, lin_g, jnp.full(batch, fast_iterations, jnp.int32), converged))
        slow_out = _last_update(x_star, jax.lax.stop_gradient(lin_star), params, *fns, names=checkpoint_names)
        pick = converged  # cases done on the fast path keep its result bit for bit

        def choose(a, b):
            return None if a is None else jnp.where(pick, a, b)

        x1, _, r1, *extras = (choose(a, b) for a, b in zip(fast_out, slow_out))
        return (x1, its, done & (pick | slow_out[1]), r1, *extras)

    def fast(_):
        x1, conv, r1, *extras = fast_out
        return (x1, jnp.full(batch, fast_iterations, jnp.int32), conv, r1, *extras)

    return jax.lax.cond(jnp.all(converged), fast, more_newton, None)


@eqx.filter_custom_jvp
def _last_update(x, lin, params, implicit_update, linearise, *, names):
    """``implicit_update(x, lin, params)``, whose derivative is the implicit-function theorem's at its output.

    Its value is the update at the frozen iterate x with the frozen linearisation ``lin`` (the
    predictor's on the fast path, the last iterate's on the slow one), computed as is.  Its tangent
    is that of ``implicit_update(x1, linearise(x1), params)`` in ``params`` at the output x1: for
    x1 = x - J^-1 R(x; p) that is -J(x1)^-1 dR/dp at x1, the derivative of the solution, where
    differentiating the update as made (J at x) would be off by first order in the distance of x
    from the solution -- the predictor's error, far above the Newton tolerance.  Extras that follow
    the last update to first order (the force at the end of the step) get the tangent of their
    value at the solution likewise.  Only a differentiated run evaluates the linearisation at x1.
    """
    return implicit_update(x, lin, params)


@_last_update.def_jvp
def _last_update_jvp(primals, tangents, *, names):
    x, lin, params, implicit_update, linearise = primals  # x and lin are frozen: symbolic-zero tangents
    out = implicit_update(x, lin, params)
    x1 = jax.lax.stop_gradient(out[0])
    lin1 = linearise(x1, stop_array_gradients(params))
    if names is not None:  # what the reverse pass of a rematerialised step needs of the solve
        x1, lin1 = checkpoint_name(x1, names[1]), checkpoint_name(lin1, names[0])
    # in params and in what implicit_update closes over (nothing differentiated, by contract)
    t_in = tangents[2:4]
    differentiated = jax.tree.map(lambda t: t is not None, t_in, is_leaf=lambda v: v is None)
    diff, rest = eqx.partition((params, implicit_update), differentiated)  # (t_in is None where diff is)

    def at_solution(d):
        p, fn = eqx.combine(d, rest)
        return fn(x1, lin1, p)

    _, t_out = jax.jvp(at_solution, (diff,), (t_in,))
    t_out = jax.tree.map(lambda t, o: t if eqx.is_inexact_array(o) else None, t_out, out)
    return out, t_out
