"""The Newton iteration of an implicit step, shared by every implicit solver.

A step's unknowns x (leading axis: the unknowns, trailing axes: independent cases) solve R(x) = 0.
The iteration has a fast path that a smooth response takes on every step -- linearise at the
predictor, one update, then one more update whose size is the convergence test -- and only the
cases that fail the test continue with full Newton (a Jacobian per update), inside a
``lax.while_loop`` that runs while any case is active.  Derivatives never flow through the
iterations: the last update (``implicit_update``) is made at a frozen iterate and linearisation,
so its derivative is the implicit-function theorem's -J^-1 dR/dparams.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp
from jax.ad_checkpoint import checkpoint_name


def solve_with_fast_path(
    linearise: Callable[[Any], Any],
    update: Callable[[Any, Any], Any],
    implicit_update: Callable[[Any, Any], tuple],
    guess,
    *,
    small: Callable[[Any, Any], Any],
    max_iterations: int,
    batch: tuple[int, ...],
    fast_iterations: int = 1,
    checkpoint_names: tuple[str, str] | None = None,
):
    """Newton from ``guess``; returns (x, iterations, converged, residual, *extras) per case.

    ``linearise(x)``: what an update needs at x (a Jacobian, with the residual if it comes along),
    evaluated on frozen inputs; ``update(x, lin)``: the Newton update dx (x -> x - dx) with that
    linearisation; ``implicit_update(x, lin) -> (x1, converged, residual, *extras)``: the last,
    differentiable update, whose size is the convergence test.  ``small(dx, x)``: the per-case
    convergence test of the full iterations.  ``fast_iterations`` is the count the fast path
    reports (the number of updates it makes that the caller counts).  ``checkpoint_names``
    (jacobian, solution) tags the values a rematerialising reverse pass should keep.
    """
    lin_g = linearise(guess)
    x_a = guess - update(guess, lin_g)
    if checkpoint_names is not None:
        lin_g = checkpoint_name(lin_g, checkpoint_names[0])
        x_a = checkpoint_name(x_a, checkpoint_names[1])
    fast_out = implicit_update(x_a, lin_g)
    converged = fast_out[1]

    def more_newton(_):
        def cond(carry):
            _, _, it, done = carry
            return jnp.any((it < max_iterations) & ~done)

        def body(carry):
            x, lin_prev, it, done = carry
            lin = linearise(x)
            dx = update(x, lin)
            active = (it < max_iterations) & ~done
            x_new = x - dx
            # finished cases keep their iterate and linearisation (as vmap would)
            lin_kept = jax.tree.map(lambda a, b: jnp.where(active, a, b), lin, lin_prev)
            return (jnp.where(active, x_new, x), lin_kept, it + active, done | (active & small(dx, x_new)))

        start = jax.lax.stop_gradient(fast_out[0])
        x_star, lin_star, its, done = jax.lax.while_loop(
            cond, body, (start, lin_g, jnp.full(batch, fast_iterations, jnp.int32), converged))
        if checkpoint_names is not None:
            x_star = checkpoint_name(x_star, checkpoint_names[1])
        slow_out = implicit_update(x_star, jax.lax.stop_gradient(lin_star))
        pick = converged  # cases done on the fast path keep its result bit for bit

        def choose(a, b):
            return None if a is None else jnp.where(pick, a, b)

        x1, _, r1, *extras = (choose(a, b) for a, b in zip(fast_out, slow_out))
        return (x1, its, done & (pick | slow_out[1]), r1, *extras)

    def fast(_):
        x1, conv, r1, *extras = fast_out
        return (x1, jnp.full(batch, fast_iterations, jnp.int32), conv, r1, *extras)

    return jax.lax.cond(jnp.all(converged), fast, more_newton, None)
