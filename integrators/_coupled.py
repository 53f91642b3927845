"""Modal systems coupled to rigid coordinates: the step of the papers' scheme with extra states.

A structure whose modal coordinates q (l of them) share forces and inertia with m rigid
coordinates z (a dropped mass, a strut's sliding tube, a wheel hub):

    q'' + 2 zeta omega q' + omega^2 q = N       N: everything else on the modes (coupling
                                                 inertia, contact, polynomial stiffness, ...)
    the term's m + l equations of motion R(t, z, z', z'', q, q', q'', N) = 0.

One step (Cacciola-Muscolino for the modes, seed eq. 25; the average-acceleration Newmark rule,
i.e. the trapezoidal rule, for z) is affine in the unknowns y = (z''_1, N_1):

    q1, q1' = Theta0 (q0, q0') + Gamma0 e2 N0 + Gamma1 e2 N1
    z1 = z0 + dt z0' + dt^2/4 (z0'' + z1''),   z1' = z0' + dt/2 (z0'' + z1''),

so the term states its equations at the end of the step and the engine solves R(y) = 0 by
Newton (:func:`integrators._newton.solve_with_fast_path`), differentiates the converged step by
the implicit-function theorem (through the scan with rematerialised steps, or by the reverse pass
of :class:`integrators.DiscreteAdjoint`), and reports per case the largest iteration count, the
largest residual and the first failing step.  Velocity-dependent
forces and inertial coupling (a mass matrix shared by z and q) need nothing more: they are
functions of the end state.  Second order and exact for the linear modal part.
"""


import abc
from collections.abc import Callable
from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import Array, Bool, Float, Int

from ._adjoint import AbstractAdjoint, CheckpointAdjoint
from ._linalg import solve_small
from ._newton import solve_with_fast_path
from ._progress import progress_callback
from ._solver._base import StepStats, expand_modes
from ._transition import forcing_columns, transition_matrix
from ._tree import stop_array_gradients


class CoupledState(eqx.Module):
    """The state at one time: rigid coordinates with their rates and accelerations, modes, modal load.

    Rigid arrays are (m, *cases), modal ones (l, *cases); ``n`` is the modal right-hand side N.
    """

    z: Float[Array, " m *batch"]
    zd: Float[Array, " m *batch"]
    zdd: Float[Array, " m *batch"]
    q: Float[Array, " l *batch"]
    v: Float[Array, " l *batch"]
    n: Float[Array, " l *batch"]

    @property
    def unknowns(self) -> Float[Array, " ml *batch"]:
        """What a step solves for, y = (z'', N), at this time."""
        return jnp.concatenate([self.zdd, self.n])


class AbstractCoupledCoefficients(eqx.Module):
    """What a term's equations see of a step: the end state as an affine function of y = (z''_1, N_1).

    ``predict(start, y)`` is that end state; the partial derivatives a closed-form Jacobian needs
    are ``dq_dn`` / ``dv_dn`` (of q, q' in N), ``dqdd_dn`` (of q'' = N - 2 zeta omega q' - omega^2 q)
    and ``dz_dzdd`` / ``dzd_dzdd`` (of z, z' in z'').  ``dt`` is the step (a force law may scale
    with it, e.g. a regularisation width tied to the step's stability limit).
    """

    damping: eqx.AbstractVar[Float[Array, " l *batch"]]
    stiffness: eqx.AbstractVar[Float[Array, " l *batch"]]
    dt: eqx.AbstractVar[Float[Array, ""]]

    @abc.abstractmethod
    def predict(self, start: CoupledState, y) -> CoupledState:
        """The end state from ``start`` and the unknowns y = (z''_1, N_1)."""

    @property
    @abc.abstractmethod
    def dq_dn(self) -> Float[Array, " l *batch"]: ...

    @property
    @abc.abstractmethod
    def dv_dn(self) -> Float[Array, " l *batch"]: ...

    @property
    @abc.abstractmethod
    def dz_dzdd(self) -> Float[Array, ""]: ...

    @property
    @abc.abstractmethod
    def dzd_dzdd(self) -> Float[Array, ""]: ...

    @property
    def dqdd_dn(self):
        return 1.0 - self.damping * self.dv_dn - self.stiffness * self.dq_dn

    def modal_acceleration(self, state: CoupledState):
        """q'' = N - 2 zeta omega q' - omega^2 q."""
        return state.n - self.damping * state.v - self.stiffness * state.q


class CoupledStepCoefficients(AbstractCoupledCoefficients):
    """The Cacciola-Muscolino step's constant coefficients (per mode; they depend on omega, zeta and dt only).

    The end state is affine in y: ``dq_dn`` / ``dv_dn`` are Gamma1 e2, ``dz_dzdd`` = dt^2/4 and
    ``dzd_dzdd`` = dt/2 (the trapezoidal rule).
    """

    theta: Float[Array, "l *batch 2 2"]
    g0: Float[Array, "l *batch 2"]
    g1: Float[Array, "l *batch 2"]
    damping: Float[Array, " l *batch"]
    stiffness: Float[Array, " l *batch"]
    dt: Float[Array, ""]

    @property
    def dq_dn(self):
        return self.g1[..., 0]

    @property
    def dv_dn(self):
        return self.g1[..., 1]

    @property
    def dz_dzdd(self):
        return 0.25 * self.dt**2

    @property
    def dzd_dzdd(self):
        return 0.5 * self.dt

    def predict(self, start: CoupledState, y) -> CoupledState:
        th, g0, g1, dt = self.theta, self.g0, self.g1, self.dt
        m = start.z.shape[0]
        zdd1, n1 = y[:m], y[m:]
        q1 = th[..., 0, 0] * start.q + th[..., 0, 1] * start.v + g0[..., 0] * start.n + g1[..., 0] * n1
        v1 = th[..., 1, 0] * start.q + th[..., 1, 1] * start.v + g0[..., 1] * start.n + g1[..., 1] * n1
        z1 = start.z + dt * start.zd + 0.25 * dt**2 * (start.zdd + zdd1)
        zd1 = start.zd + 0.5 * dt * (start.zdd + zdd1)
        return CoupledState(z1, zd1, zdd1, q1, v1, n1)


class CoupledStageCoefficients(AbstractCoupledCoefficients):
    """An instant, not a step: positions and rates held, the unknowns are the accelerations and N there.

    What an explicit step solves at each of its stages (and :func:`consistent_state` at the start): the
    term's equations at a given (z, z', q, q') for y = (z'', N).  ``dt`` is the step the stages belong to.
    """

    damping: Float[Array, " l *batch"]
    stiffness: Float[Array, " l *batch"]
    dt: Float[Array, ""]

    @property
    def dq_dn(self):
        return jnp.zeros_like(self.damping)

    @property
    def dv_dn(self):
        return jnp.zeros_like(self.damping)

    @property
    def dz_dzdd(self):
        return jnp.zeros_like(self.dt)

    @property
    def dzd_dzdd(self):
        return jnp.zeros_like(self.dt)

    def predict(self, start: CoupledState, y) -> CoupledState:
        m = start.z.shape[0]
        return CoupledState(start.z, start.zd, y[:m], start.q, start.v, y[m:])


def stage_coefficients(term: "AbstractCoupledTerm", dt, batch_ndim: int) -> CoupledStageCoefficients:
    """The instantaneous coefficients of ``term`` for a step dt (cases on ``batch_ndim`` trailing axes)."""
    omega = expand_modes(term.omega, batch_ndim)
    zeta = expand_modes(term.zeta, batch_ndim)
    return CoupledStageCoefficients(2.0 * zeta * omega, omega**2, jnp.asarray(dt, omega.dtype))


class AbstractCoupledTerm(eqx.Module):
    """Equations of motion of modes coupled to ``n_rigid`` rigid coordinates.

    Subclasses provide ``omega``, ``zeta`` ((l,) or (l, *cases)), ``n_rigid`` and :meth:`residual`;
    :meth:`residual_and_jacobian` defaults to forward-mode columns (one per unknown, all cases at
    once) and may be overridden with a closed form.  ``update_scale`` is the size of y below which
    Newton updates count as small in absolute terms (an acceleration for a dropped mass: g).
    """

    omega: eqx.AbstractVar[Float[Array, " l *batch"]]
    zeta: eqx.AbstractVar[Float[Array, " l *batch"]]

    @property
    @abc.abstractmethod
    def n_rigid(self) -> int:
        """The number m of rigid coordinates."""

    @abc.abstractmethod
    def residual(self, t, end: CoupledState, coeffs: AbstractCoupledCoefficients, args) -> Float[Array, " ml *batch"]:
        """The m + l equations of motion at time t, zero at the solution (rigid rows first)."""

    def update_scale(self, args):
        return 1.0

    def residual_and_jacobian(self, t, y, start: CoupledState, coeffs: AbstractCoupledCoefficients, args):
        """(R(y), dR/dy) with the end state predicted from ``start``; dR/dy is (m+l, m+l, *cases)."""

        def r_of(yy):
            return self.residual(t, coeffs.predict(start, yy), coeffs, args)

        return r_of(y), jacobian_columns(r_of, y)


def jacobian_columns(fn, y):
    """d fn / d y as (rows, n, *cases) for fn mapping (n, *cases) -> (rows, *cases), each case on its own.

    One forward-mode pass vectorised over the n unit tangents (traced once, unlike n separate jvps).
    """
    n = y.shape[0]
    basis = jnp.eye(n, dtype=y.dtype).reshape((n, n) + (1,) * (y.ndim - 1)) * jnp.ones_like(y)[None]
    cols = jax.vmap(lambda e: jax.jvp(fn, (y,), (e,))[1])(basis)  # (n, rows, *cases)
    return jnp.moveaxis(cols, 0, 1)


def solve_unknowns(term: AbstractCoupledTerm, coeffs: AbstractCoupledCoefficients, t, start: CoupledState, guess,
                   args, *, rtol: float, max_iterations: int, checkpoint_names: tuple[str, str] | None):
    """y with R(y) = 0 for the end state ``coeffs.predict(start, y)``, by Newton from ``guess``: (y, StepStats).

    The fast path (one update at the guess's Jacobian, then the test update) and the full iterations
    of :func:`integrators._newton.solve_with_fast_path`; the convergence test is ||dy|| <= rtol
    (||y|| + the term's ``update_scale``); y is differentiable by the implicit-function theorem.
    """
    batch = start.q.shape[1:]
    rtol = max(rtol, 8 * float(jnp.finfo(start.q.dtype).eps))
    scale = stop_array_gradients(term.update_scale(args))  # (only the convergence test uses it)

    def norm(x):
        return jnp.sqrt(jnp.sum(x * x, axis=0))

    def small(dy, y):
        return norm(dy) <= rtol * (norm(y) + scale)

    # Newton sees everything frozen (solve_with_fast_path; the time too: a differentiated t0 must not reach
    # the while loop); the last update is differentiated in these by the implicit-function theorem
    params = (term, coeffs, start, args, t)

    def linearise(y, p):
        trm, cf, st, a, tt = p
        return trm.residual_and_jacobian(tt, y, st, cf, a)

    def implicit_update(y, lin, p):
        trm, cf, st, a, tt = p
        r = trm.residual(tt, cf.predict(st, y), cf, a)
        dy = solve_small(lin[1], r)
        return y - dy, small(dy, y - dy), r

    y, iterations, converged, r = solve_with_fast_path(
        linearise, lambda y, lin, p: solve_small(lin[1], lin[0]), implicit_update, jax.lax.stop_gradient(guess),
        params, small=small, max_iterations=max_iterations, batch=batch, fast_iterations=2,
        checkpoint_names=checkpoint_names)
    converged = converged & jnp.all(jnp.isfinite(y), axis=0)
    return y, StepStats(iterations, converged, norm(jax.lax.stop_gradient(r)))


def solved_unknowns(term: AbstractCoupledTerm, coeffs: AbstractCoupledCoefficients, t, start: CoupledState, y,
                    args):
    """The converged unknowns ``y`` again, differentiable by the implicit-function theorem, without Newton.

    Its derivatives are those of the converged solve, dy/dp = -J^-1 dR/dp for p in (start, term,
    coeffs, args, t), with J = dR/dy at ``y`` itself; its value is one Newton update past ``y``.
    """
    y = jax.lax.stop_gradient(y)
    s_term, s_coeffs, s_start, s_args, s_t = stop_array_gradients((term, coeffs, start, args, t))
    jac = s_term.residual_and_jacobian(s_t, y, s_start, s_coeffs, s_args)[1]
    r = term.residual(t, coeffs.predict(start, y), coeffs, args)
    return y - solve_small(jac, r)


class AbstractCoupledSolver(eqx.Module):
    """One step of a coupled term, as :func:`integrate_coupled` and its adjoints use it.

    ``step`` solves it (Newton where it has unknowns) and returns what it solved for, ``y``;
    ``replayed_step`` is the same step from a stored ``y`` without solving, ``solved_step`` the
    same again differentiable by the implicit-function theorem at ``y`` (what
    :class:`integrators.DiscreteAdjoint` differentiates).  ``checkpoint_names`` tag the Newton
    solution and Jacobian a rematerialising reverse pass keeps.
    """

    rtol: eqx.AbstractVar[float]
    max_iterations: eqx.AbstractVar[int]
    checkpoint_names: eqx.AbstractVar[tuple[str, str]]

    def __check_init__(self):
        if not (self.max_iterations >= 1):
            raise ValueError(f"max_iterations must be >= 1, got {self.max_iterations}")
        if not self.rtol >= 0:
            raise ValueError(f"rtol must be non-negative, got {self.rtol}")

    @abc.abstractmethod
    def init(self, term: AbstractCoupledTerm, dt, batch_ndim: int = 0) -> Any:
        """The step's coefficients for step size dt; they carry ``dt``."""

    @abc.abstractmethod
    def step(self, term: AbstractCoupledTerm, coeffs, t1, start: CoupledState, y_prev,
             args) -> tuple[CoupledState, Any, StepStats]:
        """(end state, y, StepStats): one step to t1 from ``start``; ``y_prev`` is y one step before ``start``."""

    @abc.abstractmethod
    def replayed_step(self, coeffs, start: CoupledState, y) -> CoupledState:
        """The end state of the step from ``start`` whose solution is ``y`` (no solve, no derivative rule)."""

    @abc.abstractmethod
    def solved_step(self, term: AbstractCoupledTerm, coeffs, t1, start: CoupledState, y, args) -> CoupledState:
        """As :meth:`replayed_step`, differentiable by the implicit-function theorem at each solve of the step."""


class CoupledCacciolaMuscolino(AbstractCoupledSolver):
    """The papers' transition-matrix step for a coupled term, Newton on y = (z''_1, N_1).

    Newton starts from the linear extrapolation of y over the last two steps with the Jacobian
    there; the update at that point is the convergence test (||dy|| <= rtol (||y|| + scale)) and
    the differentiable last step; cases that fail it continue with full Newton.
    """

    rtol: float = 1e-10
    max_iterations: int = 20
    checkpoint_names: tuple[str, str] = ("coupled_newton_jacobian", "coupled_newton_solution")

    def init(self, term: AbstractCoupledTerm, dt, batch_ndim: int = 0) -> CoupledStepCoefficients:
        omega = expand_modes(term.omega, batch_ndim)
        zeta = expand_modes(term.zeta, batch_ndim)
        cols = forcing_columns(omega, zeta, dt, 2)
        g1 = cols[..., 1]
        return CoupledStepCoefficients(transition_matrix(omega, zeta, dt), cols[..., 0] - g1, g1,
                                       2.0 * zeta * omega, omega**2, jnp.asarray(dt, omega.dtype))

    def step(self, term: AbstractCoupledTerm, coeffs: CoupledStepCoefficients, t1, start: CoupledState, y_prev,
             args):
        y, stats = solve_unknowns(term, coeffs, t1, start, 2.0 * start.unknowns - y_prev, args, rtol=self.rtol,
                                  max_iterations=self.max_iterations, checkpoint_names=self.checkpoint_names)
        return coeffs.predict(start, y), y, stats

    def replayed_step(self, coeffs: CoupledStepCoefficients, start: CoupledState, y) -> CoupledState:
        return coeffs.predict(start, y)

    def solved_step(self, term: AbstractCoupledTerm, coeffs: CoupledStepCoefficients, t1, start: CoupledState, y,
                    args) -> CoupledState:
        """The end state at the step's converged unknowns ``y``, differentiable by the implicit-function theorem.

        Its derivatives are those of the converged solve (:func:`solved_unknowns`, J at ``y`` itself, as
        :meth:`step`'s differentiable last update, whose tangent is taken at its own output); no Newton
        iteration is differentiated.  Its value is the end state one Newton update past ``y``.
        """
        return coeffs.predict(start, solved_unknowns(term, coeffs, t1, start, y, args))


class CoupledFlags(eqx.Module):
    """Per case over a run: the largest Newton count and residual, all steps good, the first bad step (-1).

    ``saves``: the same per save block, each field stacked (n_saves, *cases) (a step's number in
    ``first_failure`` counts from the run's start); None inside the scan.
    """

    max_iterations: Int[Array, " *batch"]
    max_residual: Float[Array, " *batch"]
    ok: Bool[Array, " *batch"]
    first_failure: Int[Array, " *batch"]
    saves: "CoupledFlags | None" = None

    @staticmethod
    def fresh(batch, dtype) -> "CoupledFlags":
        """The flags before any step."""
        return CoupledFlags(jnp.zeros(batch, jnp.int32), jnp.zeros(batch, dtype), jnp.ones(batch, bool),
                            jnp.full(batch, -1, jnp.int32))

    def then(self, later: "CoupledFlags") -> "CoupledFlags":
        """These flags followed by those of ``later`` steps."""
        return CoupledFlags(jnp.maximum(self.max_iterations, later.max_iterations),
                            jnp.maximum(self.max_residual, later.max_residual), self.ok & later.ok,
                            jnp.where(self.first_failure >= 0, self.first_failure, later.first_failure))


class CoupledRun(eqx.Module):
    """One run of :func:`integrate_coupled` as a value: the step and the scans an adjoint runs and differentiates.

    ``observe`` and ``record`` as for :func:`integrate_coupled` (``observe`` never None here).  Steps are
    numbered from 0; step k ends at t0 + (k + 1) dt.
    """

    solver: AbstractCoupledSolver = eqx.field(static=True)
    term: AbstractCoupledTerm
    coeffs: Any
    t0: Float[Array, ""]
    args: Any
    observe: Callable
    record: Callable | None
    n_saves: int = eqx.field(static=True)
    save_every: int = eqx.field(static=True)
    progress: bool = eqx.field(static=True)

    def end_time(self, k):
        return self.t0 + (k + 1).astype(self.t0.dtype) * self.coeffs.dt

    def step(self, carry):
        """One step with its flags: carry (k, start, y_before, observed, flags) -> (next carry, y)."""
        k, start, y_before, observed, flags = carry
        end, y, stats = self.solver.step(self.term, self.coeffs, self.end_time(k), start, y_before, self.args)
        observed = self.observe(observed, start, end)
        finite = jnp.all(jnp.isfinite(end.q), axis=0) & jnp.all(jnp.isfinite(end.z), axis=0)
        good = stats.converged & finite
        first = jnp.where((flags.first_failure < 0) & ~good, k, flags.first_failure)
        flags = CoupledFlags(jnp.maximum(flags.max_iterations, stats.iterations),
                             jnp.maximum(flags.max_residual, stats.residual), flags.ok & good, first)
        return (k + 1, end, start.unknowns, observed, flags), y

    def replayed_step(self, start: CoupledState, observed, y):
        """The step from ``start`` whose converged unknowns are ``y`` (no Newton): (end, observed)."""
        end = self.solver.replayed_step(self.coeffs, start, y)
        return end, self.observe(observed, start, end)

    def solved_step(self, k, start: CoupledState, observed, y):
        """As :meth:`replayed_step`, differentiable by the implicit-function theorem (see the solver's ``solved_step``)."""
        end = self.solver.solved_step(self.term, self.coeffs, self.end_time(k), start, y, self.args)
        return end, self.observe(observed, start, end)

    def initial_carry(self, state0: CoupledState, y_prev, observed0):
        flags0 = CoupledFlags.fresh(state0.q.shape[1:], state0.q.dtype)
        return (jnp.array(0, jnp.int32), state0, y_prev, observed0, flags0)

    def scan(self, carry0, *, checkpoint: bool = False, keep_blocks: bool = False, keep_unknowns: bool = False):
        """All save blocks: (last carry, records or None, block starts, y per step).

        The last carry's flags hold the per-block flags in ``saves``.  ``checkpoint``: each step
        rematerialised in reverse mode except its Newton solution and Jacobian (for autodiff through
        the scan).  ``keep_blocks``: also each block's starting (state, y_before, observed), stacked;
        ``keep_unknowns``: also every step's y, (n_saves, save_every, m + l, *cases); None where not kept.
        """
        def step(carry):
            return self.step(carry)

        if checkpoint:  # (of a plain function: jax.checkpoint hashes a bound method's module)
            step = jax.checkpoint(step, policy=jax.checkpoint_policies.save_only_these_names(
                *self.solver.checkpoint_names))

        def one_step(carry, _):
            carry, y = step(carry)
            return carry, (y if keep_unknowns else None)

        def save_block(carry, i):
            block_start = (carry[1], carry[2], carry[3]) if keep_blocks else None
            before = carry[4]
            # the block's own flags (what a per-save diagnostic reports), merged into the run's after it
            fresh = CoupledFlags.fresh(before.ok.shape, before.max_residual.dtype)
            carry, ys = jax.lax.scan(one_step, (*carry[:4], fresh), None, length=self.save_every)
            block = carry[4]
            carry = (*carry[:4], before.then(block))
            if self.progress:
                progress_callback(i, self.n_saves)
            kept = None if self.record is None else self.record(carry[1], carry[3])
            return carry, (kept, block_start, ys, block)

        carry, (records, starts, ys, blocks) = jax.lax.scan(save_block, carry0, jnp.arange(self.n_saves))
        run_flags = carry[4]
        carry = (*carry[:4], CoupledFlags(run_flags.max_iterations, run_flags.max_residual, run_flags.ok,
                                          run_flags.first_failure, blocks))
        return carry, records, starts, ys


def integrate_coupled(
    term: AbstractCoupledTerm,
    solver: AbstractCoupledSolver | None = None,
    *,
    state0: CoupledState,
    dt,
    n_saves: int,
    save_every: int,
    t0=0.0,
    args: Any = None,
    y_prev=None,
    observe: Callable | None = None,
    observed0: Any = None,
    record: Callable | None = None,
    progress: bool = False,
    adjoint: AbstractAdjoint | None = None,
):
    """Fixed steps dt from ``state0``: ``n_saves`` save blocks of ``save_every`` steps each.

    ``observe(observed, start, end) -> observed`` folds each step into what the scenario tracks
    (energies, peaks, the forces of the last step), starting from ``observed0``; ``record(end,
    observed)`` gives what is kept at each save (stacked over the saves; None keeps nothing).
    ``y_prev`` is y one step before ``state0`` (for the first step's extrapolation; default: y at
    ``state0``).  ``adjoint`` decides how reverse mode differentiates the run:
    :class:`integrators.CheckpointAdjoint` (the default; autodiff through the scan, each step
    rematerialised except its Newton solution and Jacobian) or :class:`integrators.DiscreteAdjoint`
    (a reverse pass over the stored block states, the implicit-function theorem at each converged
    step).  Returns (end state, observed, records or None, :class:`CoupledFlags`); a case whose step
    does not converge or turns non-finite carries on and is flagged.
    """
    solver = CoupledCacciolaMuscolino() if solver is None else solver
    if not isinstance(solver, AbstractCoupledSolver):
        raise TypeError(f"solver must be an AbstractCoupledSolver (CoupledCacciolaMuscolino(), CoupledETDRK4()), "
                        f"got {solver!r}")
    if adjoint is None:
        adjoint = CheckpointAdjoint()
    elif not isinstance(adjoint, AbstractAdjoint):
        raise TypeError(f"adjoint must be an AbstractAdjoint (CheckpointAdjoint(), DiscreteAdjoint()), got {adjoint!r}")
    batch = state0.q.shape[1:]
    dtype = state0.q.dtype
    dt = jnp.asarray(dt, dtype)
    coeffs = solver.init(term, dt, len(batch))
    y_prev = state0.unknowns if y_prev is None else y_prev
    observe = _unchanged if observe is None else observe
    run = CoupledRun(solver, term, coeffs, jnp.asarray(t0, dtype), args, observe, record, n_saves, save_every,
                     progress)
    return adjoint.coupled_loop(run, state0, y_prev, observed0)


def _unchanged(observed, start, end):
    return observed


def consistent_state(term: AbstractCoupledTerm, state: CoupledState, *, dt, t=0.0, args: Any = None,
                     iterations: int = 4):
    """``state`` with z'' and N that satisfy the term's equations of motion at its z, z', q, q'.

    A run starts from a state whose accelerations follow from the positions and rates (the equations
    are usually linear in them: one Newton update is exact; ``iterations`` are made) -- the solve an
    explicit step makes at each stage (:class:`CoupledStageCoefficients`; ``dt`` is the run's step).
    Returns the state and the residual norm per case after the last update (a caller checks it, as
    for any solve).
    """
    coeffs = stage_coefficients(term, jnp.asarray(dt, state.q.dtype), state.q.ndim - 1)

    def residual(y):
        return term.residual(t, coeffs.predict(state, y), coeffs, args)

    # (forward-mode columns of the residual, not a closed-form Jacobian: these updates are differentiated,
    # and a closed form's partials may have no derivative where a contact just begins)
    y = state.unknowns
    for _ in range(iterations):
        y = y - solve_small(jacobian_columns(residual, y), residual(y))
    r = residual(y)
    return coeffs.predict(state, y), jnp.sqrt(jnp.sum(r * r, axis=0))
