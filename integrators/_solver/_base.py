from __future__ import annotations

import abc
from typing import Any, ClassVar

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Bool, Float, Int

from .._term import AbstractModalTerm, AbstractStateTerm


def expand_modes(x, batch_ndim: int):
    """(l,) -> (l, 1, ..., 1) so per-mode arrays broadcast against q (l, *batch)."""
    x = jnp.asarray(x)
    missing = 1 + batch_ndim - x.ndim
    return x.reshape(x.shape + (1,) * missing) if missing > 0 else x


def implicit_rows(x, modes, axis: int = 0):
    """The rows of x on the implicit modes ``modes`` along ``axis`` (all of x when None).

    Slices, not gathers, when the modes are contiguous (a gather in the per-step path vectorises poorly).
    """
    if modes is None:
        return x
    idx = np.asarray(modes)
    if np.array_equal(idx, np.arange(idx[0], idx[0] + idx.size)):
        return jax.lax.slice_in_dim(x, int(idx[0]), int(idx[0]) + idx.size, axis=axis)
    return jnp.take(x, idx, axis=axis)


def with_implicit_rows(x_sub, into, modes):
    """``into`` with its rows on the implicit modes (leading axis) replaced by ``x_sub`` (x_sub when None)."""
    if modes is None:
        return x_sub
    idx = np.asarray(modes)
    if np.array_equal(idx, np.arange(idx[0], idx[0] + idx.size)):
        lo, hi = int(idx[0]), int(idx[0]) + idx.size
        return jnp.concatenate([into[:lo], x_sub, into[hi:]])
    return into.at[idx].set(x_sub)


class StepStats(eqx.Module):
    """Per-step diagnostics of an implicit solve (zeros for explicit solvers); per case."""

    iterations: Int[Array, " *batch"]
    converged: Bool[Array, " *batch"]
    residual: Float[Array, " *batch"]


class AbstractModalSolver(eqx.Module):
    """One step of a modal system whose linear part is propagated exactly.

    ``init`` builds the per-mode step coefficients once for a step size (they
    depend on omega, zeta and dt only).  ``step_with_load`` advances (q, v) from
    t0 to t0 + dt under a known modal load ``load_fn(t)``; ``step`` is the same
    for a load linear between p0 (at t0) and p1 (at t0 + dt).  A solver may
    carry a small ``state`` from step to step (``init_state``), e.g. the force
    at the end of the step, which the next step would otherwise recompute.
    """

    order: ClassVar[int]
    name: ClassVar[str]
    steps_state_terms: ClassVar[bool] = False
    """Whether the solver steps an :class:`AbstractStateTerm` (its ``state`` is then the term's z)."""
    state_terms_as_coupled: ClassVar[bool] = False
    """Whether :func:`integrators.integrate` runs an :class:`AbstractStateTerm` under this solver through the
    coupled step (its ``rtol``, ``atol`` and ``max_iterations`` set the Newton there), z as the rates of
    auxiliary coordinates."""

    @abc.abstractmethod
    def init(self, term: AbstractModalTerm | AbstractStateTerm, dt, batch_ndim: int = 0) -> Any:
        """Per-mode coefficients for step size dt, shaped (l, *batch-or-ones, ...).

        ``batch_ndim`` is the number of trailing case axes of the state q
        (0 for a single case); unbatched omega/zeta get singleton axes there.
        """

    def init_state(self, term: AbstractModalTerm, t0, q0, args) -> Any:
        """What a step hands to the next (e.g. the force at its end point); None by default."""
        return None

    @abc.abstractmethod
    def step_with_load(self, term: AbstractModalTerm, coeffs, t0, dt, q0, v0, load_fn, args, state=None):
        """Return (q1, v1, StepStats, state1); ``state`` is what ``init_state`` or the previous step gave."""

    def step(self, term, coeffs, t0, dt, q0, v0, p0, p1, args, state=None):
        """One step under a load linear between p0 and p1."""

        def load_fn(t):
            frac = (t - t0) / dt
            return p0 + frac * (p1 - p0)

        return self.step_with_load(term, coeffs, t0, dt, q0, v0, load_fn, args, state)


class AbstractImplicitSolver(AbstractModalSolver):
    """A solver whose step is implicit in the force at its end point, the structure DiscreteAdjoint differentiates.

    ``coeffs`` is ``(theta, gamma0, gamma1)``: the step is x1 = theta x0 + gamma0 (p0 + f(q0)) +
    gamma1 (p1 + f(q1)) with x = (q, v), solved for q1 on the implicit modes.  A reverse pass needs
    the force Jacobian at each step's solution (``step_with_load(..., with_jacobian=True)``) and,
    with stored solutions, the step without its Newton iterations (``replay_step``).
    """

    @abc.abstractmethod
    def step_with_load(self, term: AbstractModalTerm, coeffs, t0, dt, q0, v0, load_fn, args, state=None,
                       with_jacobian: bool = False):
        """As :meth:`AbstractModalSolver.step_with_load`; ``with_jacobian=True`` also returns d force/d q on
        the implicit modes at the solution."""

    @abc.abstractmethod
    def replay_step(self, term: AbstractModalTerm, coeffs, t0, dt, q0, v0, load_fn, args, state, q1_implicit):
        """The step again from its stored solution on the implicit modes: (q1, v1, f1, J), no Newton."""
