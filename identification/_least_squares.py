"""The package's one Levenberg-Marquardt: few parameters, many residuals, two ways to drive the loop.

``fn(theta, args) -> residuals`` (1-D; with ``has_aux`` ``(residuals, aux)``);
the Jacobian comes by forward mode (one pass carries the primal and the p
tangents: p is small, the residual vector long, e.g. a whole free-run
simulation).  The damped step and the acceptance / damping / stopping rules
are written once (:func:`_damped_step`, :func:`_after_trial`) and driven by

- ``loop="while"`` (default): a ``lax.while_loop``, traced, so the whole fit
  jits and vmaps over starting points or problems (lanes that have stopped are
  frozen); one evaluation (residuals and Jacobian at the trial point) per step.
  The diagnosis fits run this way.
- ``loop="host"``: a Python loop around one compiled residual-and-Jacobian
  evaluation (compiled once per residual function and shape, and cached).  For
  residuals that are expensive to compile, such as an FE model's eigen-solution
  and Newton equilibria, where compiling the whole loop would cost more than
  the fit; the article calibration and the static output-error fit run this way.

``optimistix.LevenbergMarquardt`` does the same job; batched under vmap on CPU
it ran 5-30x slower for the diagnosis fits, and compiling its loop around the
FE residuals of the calibration took far longer than the host loop.  The
calibration and the static fit keep it as a selectable reference
(``method="optimistix"`` / ``optimizer="optimistix"``).
"""

from __future__ import annotations

import functools
from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import Array, Bool, Float, Int

_UPDATES = ("marquardt", "nielsen")
_SCALINGS = ("marquardt", "identity")
_LOOPS = ("while", "host")


class LeastSquaresResult(eqx.Module):
    """The fit's end point and how it got there.

    ``theta``: the minimiser; ``cost``: sum r^2 there (``initial_cost`` at the
    start); ``converged``: a stopping rule held (not ``max_steps``); ``steps``:
    LM iterations (trial evaluations); ``residuals``, ``jacobian`` and ``aux``
    at ``theta`` (``aux``: ``fn``'s auxiliary output with ``has_aux``, else
    None), in both loops.
    """

    theta: Float[Array, " p"]
    cost: Float[Array, ""]
    converged: Bool[Array, ""]
    steps: Int[Array, ""]
    initial_cost: Float[Array, ""]
    residuals: Float[Array, " n"]
    jacobian: Float[Array, "n p"]
    aux: Any = None


def residuals_and_jacobian(fn, theta, args, has_aux: bool = False):
    """(r, J = dr/dtheta, aux) in one forward-mode pass (aux None without ``has_aux``)."""

    def both(x):
        out = fn(x, args)
        r, aux = out if has_aux else (out, None)
        return r, (r, aux)

    J, (r, aux) = jax.jacfwd(both, has_aux=True)(theta)
    return r, J, aux


def _sum_squares(r):
    cost = jnp.sum(r**2)
    return jnp.where(jnp.isfinite(cost), cost, jnp.inf)


def _damped_step(r, J, lam, scaling: str):
    """The LM step (J^T J + lam D) delta = -J^T r, the gradient J^T r and the decrease the linear model predicts.

    D = diag(J^T J) (Marquardt's scaling; a tiny multiple of the mean diagonal
    keeps it regular) or, for ``"identity"``, I."""
    g = J.T @ r
    H = J.T @ J
    p = H.shape[0]
    if scaling == "marquardt":
        d = jnp.diag(H) + 1e-12 * (jnp.trace(H) / p + 1e-300)
    else:
        d = jnp.ones(p, H.dtype)
    step = -jnp.linalg.solve(H + lam * jnp.diag(d), g)
    predicted = -(2.0 * g @ step + step @ H @ step)
    return step, g, predicted


def _after_trial(theta, cost, cost_new, step, g, predicted, lam, nu, calm, *, rtol, xtol, gtol, patience,
                 update, max_damping):
    """Accept or reject the trial, update the damping and count "calm" steps: (accept, lam, nu, calm)."""
    ok = jnp.isfinite(cost_new) & (cost_new < cost)
    # a rejected step is calm too where the linear model predicted a decrease under rtol: at the minimum,
    # rounding alone decides whether such a step is accepted, and rejected ones would only raise the damping
    # to max_damping (some 20 steps, each a full simulation in the diagnosis) without moving theta
    rel = jnp.where(ok, cost - cost_new, predicted) / jnp.maximum(cost, 1e-300)
    small = rel < rtol
    if xtol > 0:  # a step this small ends the fit whether or not rounding let it lower the cost
        small = small | (jnp.linalg.norm(step) <= xtol * (jnp.linalg.norm(theta) + xtol))
    calm = jnp.where(small, calm + 1, jnp.where(ok, 0, calm))
    calm = jnp.where(lam > max_damping, patience, calm)
    if gtol > 0:
        stationary = jnp.max(jnp.abs(g)) <= gtol
        calm = jnp.where(stationary, patience, calm)
        ok = ok & ~stationary
    if update == "nielsen":
        rho = (cost - cost_new) / jnp.maximum(predicted, 1e-300)
        lam_new = jnp.where(ok, lam * jnp.maximum(1.0 / 3.0, 1.0 - (2.0 * rho - 1.0) ** 3), lam * nu)
        nu = jnp.where(ok, 2.0, 2.0 * nu)
    else:
        lam_new = jnp.where(ok, lam / 3.0, lam * 4.0)
    return ok, lam_new, nu, calm


def levenberg_marquardt(fn, theta0, args=None, *, max_steps=40, rtol: float = 1e-7, xtol: float = 0.0,
                        gtol: float = 0.0, patience: int = 2, damping0: float = 1e-3, update: str = "marquardt",
                        scaling: str = "marquardt", relative_damping: bool = False, max_damping: float = 1e10,
                        has_aux: bool = False,
                        loop: str = "while", compiler_options: dict | None = None) -> LeastSquaresResult:
    """Minimise sum(fn(theta, args)**2) from ``theta0`` (shape (p,)).

    Step: (J^T J + mu D) delta = -J^T r with D = diag(J^T J) (``scaling=
    "marquardt"``) or I (``"identity"``); mu starts at ``damping0``, times
    max(diag(J^T J)) at the start with ``relative_damping``.  A step is accepted
    if the cost is finite and lower.  Damping update: ``"marquardt"`` divides mu
    by 3 on acceptance and multiplies it by 4 on rejection; ``"nielsen"`` uses
    the gain ratio rho = actual / predicted decrease: mu *= max(1/3, 1 - (2 rho
    - 1)^3) on acceptance, mu *= nu, nu *= 2 on rejection (Nielsen 1999).
    Stopping: an accepted step whose relative cost decrease is under ``rtol``, a
    rejected one whose predicted relative decrease is, or any step with |delta| <=
    ``xtol`` (|theta| + ``xtol``) (if ``xtol`` > 0), is "calm"; the fit stops after ``patience`` calm steps in a row, when
    max|J^T r| <= ``gtol`` (if ``gtol`` > 0), when mu exceeds ``max_damping``
    (no descent left), or after ``max_steps`` (may be traced in the while loop).
    The first three count as converged.  A start whose cost is not finite ends
    the fit at once, not converged.  A non-finite residual is a rejected step,
    so ``fn`` may signal "no solution here" with inf/NaN (a failed inner
    solve, say).  Regularisation toward a prior: append sqrt(lambda) * (theta -
    prior) to the residual.

    ``loop``: ``"while"`` (traced; jit/vmap the call) or ``"host"`` (a Python
    loop around one compiled evaluation, jitted here with ``compiler_options``;
    ``fn`` and ``args`` are then the cache key: pass a module-level function and
    put the data in ``args`` to reuse the compilation across calls).
    """
    if update not in _UPDATES:
        raise ValueError(f"update must be one of {_UPDATES}, got {update!r}")
    if scaling not in _SCALINGS:
        raise ValueError(f"scaling must be one of {_SCALINGS}, got {scaling!r}")
    if loop not in _LOOPS:
        raise ValueError(f"loop must be one of {_LOOPS}, got {loop!r}")
    rules = dict(rtol=rtol, xtol=xtol, gtol=gtol, patience=patience, update=update, max_damping=max_damping)
    damping = (damping0, relative_damping)
    if loop == "host":
        return _host_loop(fn, theta0, args, max_steps, damping, scaling, has_aux, compiler_options, rules)
    return _while_loop(fn, theta0, args, max_steps, damping, scaling, has_aux, rules)


def _initial_damping(damping, J0):
    damping0, relative = damping
    return damping0 * jnp.max(jnp.sum(J0**2, axis=0)) if relative else jnp.asarray(damping0, J0.dtype)


def _while_loop(fn, theta0, args, max_steps, damping, scaling, has_aux, rules):
    # One pass per LM step: residuals AND Jacobian at the trial point (forward mode: the primal rides along
    # with the tangents).  An accepted trial's Jacobian is the next step's; after a rejection the step is
    # solved again from the (r, J) carried at theta.  The iterates are those of "Jacobian at theta, then a
    # primal trial" in one pass per step instead of two; a rejected trial's Jacobian is the price (in the
    # diagnosis' whole-record fits a Jacobian pass costs about 8x a primal one: 20 tangents, 2026-12-25;
    # under vmap a primal-only trial would not save it, as every lane computes both branches).  The pass at
    # theta0 is the loop's first iteration (no LM step), so the compiled loop holds one copy of ``fn``.
    theta0 = jnp.asarray(theta0)
    dtype = theta0.dtype
    patience = rules["patience"]
    shapes = jax.eval_shape(lambda th: residuals_and_jacobian(fn, th, args, has_aux), theta0)

    def cond(s):
        return s["first"] | ((s["k"] < max_steps) & (s["calm"] < patience) & jnp.isfinite(s["cost"]))

    def body(s):
        first = s["first"]
        r_t, J_t, aux_t = residuals_and_jacobian(fn, s["trial"], args, has_aux)
        cost_t = _sum_squares(r_t)
        ok, lam, nu, calm = _after_trial(s["theta"], s["cost"], cost_t, s["step"], s["g"], s["predicted"],
                                         s["lam"], s["nu"], s["calm"], **rules)
        lam0 = _initial_damping(damping, J_t) if damping[1] else s["lam"]
        ok = first | ok
        new, old = (s["trial"], r_t, J_t, aux_t, cost_t), (s["theta"], s["r"], s["J"], s["aux"], s["cost"])
        theta, r, J, aux, cost = jax.tree.map(lambda a, b: jnp.where(ok, a, b), new, old)
        lam, nu, calm = (jnp.where(first, a, b) for a, b in ((lam0, lam), (s["nu"], nu), (s["calm"], calm)))
        step, g, predicted = _damped_step(r, J, lam, scaling)
        return dict(first=jnp.zeros((), bool), trial=theta + step, theta=theta, r=r, J=J, aux=aux, cost=cost,
                    cost0=jnp.where(first, cost_t, s["cost0"]), lam=lam, nu=nu, k=s["k"] + jnp.where(first, 0, 1),
                    calm=calm, step=step, g=g, predicted=predicted)

    r0, J0, aux0 = jax.tree.map(lambda x: jnp.zeros(x.shape, x.dtype), shapes)
    p = theta0.shape[0]
    s = dict(first=jnp.ones((), bool), trial=theta0, theta=theta0, r=r0, J=J0, aux=aux0,
             cost=jnp.asarray(jnp.inf, dtype), cost0=jnp.asarray(jnp.inf, dtype), lam=jnp.asarray(damping[0], dtype),
             nu=jnp.asarray(2.0, dtype), k=jnp.asarray(0), calm=jnp.asarray(0), step=jnp.zeros(p, dtype),
             g=jnp.zeros(p, dtype), predicted=jnp.zeros((), dtype))
    s = jax.lax.while_loop(cond, body, s)
    return LeastSquaresResult(s["theta"], s["cost"], s["calm"] >= patience, s["k"], s["cost0"], s["r"], s["J"],
                              s["aux"] if has_aux else None)


@functools.lru_cache(maxsize=64)
def _compiled_evaluation(fn, has_aux, options):
    return jax.jit(lambda th, args: residuals_and_jacobian(fn, th, args, has_aux),
                   compiler_options=dict(options) if options else None)


def _host_loop(fn, theta0, args, max_steps, damping, scaling, has_aux, compiler_options, rules):
    evaluate = _compiled_evaluation(fn, has_aux, tuple(sorted((compiler_options or {}).items())))
    patience = rules["patience"]
    theta = jnp.asarray(theta0, float)
    r, J, aux = evaluate(theta, args)
    cost = cost0 = _sum_squares(r)
    lam, nu, calm, k = _initial_damping(damping, J), jnp.asarray(2.0, theta.dtype), 0, 0
    while k < max_steps and calm < patience and bool(jnp.isfinite(cost)):
        step, g, predicted = _damped_step(r, J, lam, scaling)
        trial = theta + step
        r_t, J_t, aux_t = evaluate(trial, args)  # the trial's Jacobian is the next step's when accepted
        cost_t = _sum_squares(r_t)
        ok, lam, nu, calm_new = _after_trial(theta, cost, cost_t, step, g, predicted, lam, nu, calm, **rules)
        calm, k = int(calm_new), k + 1
        if bool(ok):
            theta, r, J, aux, cost = trial, r_t, J_t, aux_t, cost_t
    return LeastSquaresResult(theta, jnp.asarray(cost), jnp.asarray(calm >= patience), jnp.asarray(k),
                              jnp.asarray(cost0), r, J, aux)
