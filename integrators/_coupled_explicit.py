"""The explicit step for coupled terms: ETDRK4 on the modes, classical RK4 on the rigid coordinates.

A coupled term states its equations R(t, z, z', z'', q, q', q'', N) = 0 for the unknowns
y = (z'', N).  At an instant with given (z, z', q, q') these are what an explicit method needs:
the accelerations of the rigid coordinates and the right-hand side N of the modes.  So each
Cox-Matthews stage solves the term's equations there (Newton, usually one update: the equations are
linear in the accelerations when a mass matrix couples them), and the stages combine as in
:class:`integrators.ETDRK4`: the modes' linear part exactly (the phi-functions), (z, z') with no
linear part, where the stages are classical RK4's.  The terms need nothing new: they see the
instant as :class:`CoupledStageCoefficients` (the end state equals the start, dq/dN = 0, dq''/dN = 1).

Per step: three stage solves and one at the end state (whose y is the next step's first stage,
so a run starts from a consistent state: :func:`integrators.consistent_state`).  Order 4 for
smooth forces; stable while the forces' own rates (a tire's stiffness on the dropped mass) keep dt
within RK4's region -- the structure's modes impose no limit.
"""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp
from jaxtyping import Array, Float

from ._coupled import (
    AbstractCoupledSolver,
    AbstractCoupledTerm,
    CoupledStageCoefficients,
    CoupledState,
    solve_unknowns,
    solved_unknowns,
    stage_coefficients,
)
from ._solver._base import StepStats
from ._solver._etdrk4 import cox_matthews_coefficients, cox_matthews_step


class CoupledETDRK4Coefficients(eqx.Module):
    """The modes' ETDRK4 coefficients (those of :meth:`integrators.ETDRK4.init`) and the stages' instant."""

    modal: tuple
    stage: CoupledStageCoefficients

    @property
    def dt(self) -> Float[Array, ""]:
        return self.stage.dt


class CoupledETDRK4(AbstractCoupledSolver):
    """Explicit, order 4: Cox-Matthews ETDRK4 with a solve of the term's equations at each stage.

    ``y`` of a step is its four solves' unknowns stacked, (4, m + l, *cases): the three inner
    stages and the end state.  ``rtol``, ``max_iterations``: the stage solves' Newton.
    """

    rtol: float = 1e-10
    max_iterations: int = 20
    checkpoint_names: tuple[str, str] = ("coupled_stage_jacobian", "coupled_stage_solution")

    def init(self, term: AbstractCoupledTerm, dt, batch_ndim: int = 0) -> CoupledETDRK4Coefficients:
        dt = jnp.asarray(dt, jnp.result_type(term.omega))
        modal = cox_matthews_coefficients(term.omega, term.zeta, dt, batch_ndim)
        return CoupledETDRK4Coefficients(modal, stage_coefficients(term, dt, batch_ndim))

    def _stages(self, coeffs: CoupledETDRK4Coefficients, t1, start: CoupledState, unknowns_at):
        """The step with ``unknowns_at(i, t, instant, previous y) -> (y, stats)`` giving the i-th solve's y."""
        m = start.z.shape[0]
        dt = coeffs.dt
        t0 = t1 - dt

        def instant(q, v, zz, y):
            return CoupledState(zz[:m], zz[m:], y[:m], q, v, y[m:])

        def rhs_of(y, zz):  # (N; the rates of (z, z'); what the next stage starts its solve from)
            return y[m:], jnp.concatenate([zz[m:], y[:m]])

        def rhs(stage, t, q, v, zz, previous):  # stages 1-3 solve; the first is the start's own y
            y_before = previous[0]
            y, stats = unknowns_at(stage - 1, t, instant(q, v, zz, y_before), y_before)
            return (*rhs_of(y, zz), (y, stats))

        zz0 = jnp.concatenate([start.z, start.zd])
        y0 = start.unknowns
        first = (*rhs_of(y0, zz0), (y0, None))
        q1, v1, zz1, (_, a, b, c) = cox_matthews_step(coeffs.modal, t0, dt, start.q, start.v, zz0, rhs, first)
        y_end, s_end = unknowns_at(3, t1, instant(q1, v1, zz1, c[0]), c[0])
        end = instant(q1, v1, zz1, y_end)
        return end, jnp.stack([a[0], b[0], c[0], y_end]), (a[1], b[1], c[1], s_end)

    def step(self, term: AbstractCoupledTerm, coeffs: CoupledETDRK4Coefficients, t1, start: CoupledState, y_prev,
             args):
        def solve(i, t, at, guess):
            return solve_unknowns(term, coeffs.stage, t, at, guess, args, rtol=self.rtol,
                                  max_iterations=self.max_iterations, checkpoint_names=self.checkpoint_names)

        end, ys, stats = self._stages(coeffs, t1, start, solve)
        ok = stats[0].converged & stats[1].converged & stats[2].converged & stats[3].converged
        its = jnp.maximum(jnp.maximum(stats[0].iterations, stats[1].iterations),
                          jnp.maximum(stats[2].iterations, stats[3].iterations))
        res = jnp.maximum(jnp.maximum(stats[0].residual, stats[1].residual),
                          jnp.maximum(stats[2].residual, stats[3].residual))
        return end, ys, StepStats(its, ok, res)

    def replayed_step(self, coeffs: CoupledETDRK4Coefficients, start: CoupledState, y) -> CoupledState:
        # (the stages' times do not matter: the stored solves are taken as they are)
        return self._stages(coeffs, coeffs.dt, start, lambda i, t, at, guess: (y[i], None))[0]

    def solved_step(self, term: AbstractCoupledTerm, coeffs: CoupledETDRK4Coefficients, t1, start: CoupledState, y,
                    args) -> CoupledState:
        """The step at its stored solves ``y``, each differentiable by the implicit-function theorem."""
        def solved(i, t, at, guess):
            return solved_unknowns(term, coeffs.stage, t, at, y[i], args), None

        return self._stages(coeffs, t1, start, solved)[0]
