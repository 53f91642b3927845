"""First-order states and modes sharing a load: the partitioned step, with a discrete controller.

m first-order states x and l modes q, coupled both ways:

    x' = f(t, x, q, q', u)                                         the term's ``rate``
    q'' + 2 zeta omega q' + omega^2 q + gamma(q) = p(t, x, q, q', u)  the term's ``modal_load``

u are controls, held over a step (zero-order hold) and set once per step by a discrete
controller.  One step t_k -> t_k+1 of :class:`PartitionedCacciolaMuscolino`: the unknown is the modal end state s = (q1, q1').  For a guess
s, (1) x is advanced by classical RK4 with the modes linear in time between (q0, q0') and s;
(2) the modal load p1 follows at the new x and s; (3) the modes advance by the transition-matrix
(Cacciola-Muscolino) step under loads linear over the step,

    z1 = Theta0 z0 + Gamma0 e2 (p0 - gamma(q0)) + Gamma1 e2 (p1 - gamma(q1)) =: G(s).

s = G(s) is solved by a chord Newton with the Jacobian I - dG/ds taken with x held (forward mode),
inside ``lax.while_loop``, until ||ds|| <= atol + rtol ||s|| (q' weighted by dt); the Jacobian is
reused for ``jacobian_every`` steps unless a step needed more than ``refresh_iterations``.  The
Newton iteration solves the modal nonlinearity and the two-way coupling together: a plain
fixed-point iteration diverges where the load damps the modes strongly (p1 depends on q1').
Derivatives never flow through the iterations: with :class:`CheckpointAdjoint` one live Newton
update at the converged point, with the exact Jacobian there, gives the implicit-function
derivative; without an adjoint the converged values are used as they are (a smaller program).
:class:`DiscreteAdjoint` differentiates the same converged steps in a reverse pass of its own
(:mod:`integrators._partitioned_adjoint`), keeping about sqrt(n_steps) states.

:class:`PartitionedETDRK4` is the explicit alternative, order 4: Cox-Matthews ETDRK4 on [q, q', x]
with the modes' linear block propagated exactly and x's linear part zero (its stages then are
classical RK4's); no iterations, but the coupling's own rates (aerodynamic damping of the modes)
must stay within RK4's stability region.  Each solver states its step (:class:`AbstractPartitionedSolver`).

After each step the controller may freeze the run (an event such as a touchdown): from then on
every step keeps the state it starts from.  Per step the engine reports the iteration count and
the convergence flag; a run's first failure is a :class:`RESULTS` item, never a NaN.  A term with
no modes (l = 0) is plain RK4.
"""


import abc
from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax.core import Tracer
from jaxtyping import Array, Bool, Float, Int

from ._adjoint import AbstractAdjoint, CheckpointAdjoint, DiscreteAdjoint
from ._partitioned_adjoint import discrete_partitioned
from ._progress import progress_callback
from ._results import RESULTS, where_results
from ._solver import ETDRK4
from ._term import AbstractStateTerm
from ._transition import forcing_columns, transition_matrix
from ._tree import stop_array_gradients


class PartitionedState(eqx.Module):
    """First-order states x (m,), modes q and rates v (l,), and the modal load p at one time."""

    x: Float[Array, " m"]
    q: Float[Array, " l"]
    v: Float[Array, " l"]
    p: Float[Array, " l"]


class PartitionedCoefficients(eqx.Module):
    """The modal step's constant matrices per mode: Theta0(dt) (l, 2, 2), Gamma0 e2 and Gamma1 e2 (l, 2)."""

    theta: Float[Array, "l 2 2"]
    g0: Float[Array, "l 2"]
    g1: Float[Array, "l 2"]

    def propagate(self, q0, v0, n0, n1):
        """(q1, q1') of the modes under the loads n0 -> n1, linear over the step."""
        th, g0, g1 = self.theta, self.g0, self.g1
        q1 = th[:, 0, 0] * q0 + th[:, 0, 1] * v0 + g0[:, 0] * n0 + g1[:, 0] * n1
        v1 = th[:, 1, 0] * q0 + th[:, 1, 1] * v0 + g0[:, 1] * n0 + g1[:, 1] * n1
        return q1, v1


class AbstractPartitionedTerm(eqx.Module):
    """The equations of a partitioned system (module docstring).

    Subclasses provide ``omega``, ``zeta`` ((l,), l may be 0), :meth:`rate` and :meth:`modal_load`;
    :meth:`gamma` (the nonlinear restoring force) defaults to none, :meth:`record` (what a run keeps
    per step) to the state.  ``aux`` is whatever :meth:`rate` computes on the way (forces, flow
    quantities) and hands to :meth:`modal_load` and :meth:`record`.
    """

    omega: eqx.AbstractVar[Float[Array, " l"]]
    zeta: eqx.AbstractVar[Float[Array, " l"]]

    @abc.abstractmethod
    def rate(self, t, x, q, v, controls, args) -> tuple[Float[Array, " m"], Any]:
        """(x', aux) at time t."""

    @abc.abstractmethod
    def modal_load(self, t, x, q, v, controls, aux, args) -> Float[Array, " l"]:
        """p, the load on the modes, at the state where :meth:`rate` gave ``aux``."""

    def gamma(self, q) -> Float[Array, " l"]:
        return jnp.zeros_like(q)

    def record(self, t, state: PartitionedState, aux, controls, args) -> Any:
        """What a run keeps at the end t of each step (``state``: after the freeze rule; ``aux``: of the step)."""
        return state


class AbstractController(eqx.Module):
    """A discrete controller: sets the controls once per step, from the state at its start.

    :meth:`settle` sees the step's end and may freeze the run (an event: a touchdown, a stop);
    a frozen step keeps its start state and the controller state from before it.
    """

    @abc.abstractmethod
    def init(self, t0, state: PartitionedState, args) -> Any:
        """The controller state at the start of a run."""

    @abc.abstractmethod
    def __call__(self, t, dt, state: PartitionedState, controller_state, args) -> tuple[Any, Any]:
        """(controls held over the step from t, the controller state after it)."""

    def settle(self, t1, end: PartitionedState, aux, before, after, args) -> tuple[Any, Bool[Array, ""]]:
        """(controller state, freeze): after a step ending at t1; ``before``/``after``: the states around it."""
        return after, jnp.array(False)


class ConstantController(AbstractController):
    """Fixed controls (stick-fixed flight, a constant input); never freezes."""

    controls: Any

    def init(self, t0, state, args):
        return None

    def __call__(self, t, dt, state, controller_state, args):
        return self.controls, controller_state


def partitioned_state(term: AbstractPartitionedTerm, x, q, v, controls, *, t=0.0, args: Any = None
                      ) -> PartitionedState:
    """The state at (x, q, q') with its modal load (a run's start)."""
    _, aux = term.rate(t, x, q, v, controls, args)
    return PartitionedState(x, q, v, term.modal_load(t, x, q, v, controls, aux, args))


class PartitionedStep(eqx.Module):
    """What a solver's step gives: the end state, the term's ``aux`` there, the unknowns it converged to
    (``solution``, what :meth:`AbstractPartitionedSolver.solved_step` takes again; empty for an explicit
    step), its iteration count and whether it converged to a finite state."""

    end: PartitionedState
    aux: Any
    solution: Float[Array, " n"]
    iterations: Int[Array, ""]
    converged: Bool[Array, ""]


class AbstractPartitionedSolver(eqx.Module):
    """One step of :func:`integrate_partitioned` (the engine adds the controller, the freeze rule and the records).

    ``init``: the step's constant coefficients for a step size; ``init_memory``: what a step hands to
    the next (a reused Jacobian; None by default); ``step``: the step from ``start`` under held
    ``controls``; ``solved_step``: the same step at its converged unknowns, differentiable without
    iterating (the implicit-function theorem for an implicit step), which :class:`DiscreteAdjoint`
    differentiates step by step in its reverse pass.
    """

    @abc.abstractmethod
    def init(self, term: AbstractPartitionedTerm, dt) -> Any:
        """The step's coefficients for step size dt."""

    def init_memory(self, term: AbstractPartitionedTerm, coeffs, dtype) -> Any:
        return None

    @abc.abstractmethod
    def step(self, term, coeffs, k, t, dt, start: PartitionedState, controls, memory, args,
             differentiable: bool) -> tuple[PartitionedStep, Any]:
        """(the step k from t, the memory for the next step); ``differentiable``: autodiff will see it."""

    @abc.abstractmethod
    def solved_step(self, term, coeffs, t, dt, start: PartitionedState, controls, solution, args
                    ) -> tuple[PartitionedState, Any]:
        """(end state, aux): the step from t whose unknowns converged to ``solution``, no iterations."""


class PartitionedCacciolaMuscolino(AbstractPartitionedSolver):
    """RK4 for x, the transition-matrix step for the modes, chord Newton on their end state (module docstring).

    ``jacobian_every``: steps between fresh coupling Jacobians (1: every step);
    ``refresh_iterations``: a step that needed more iterations refreshes it for the next.
    """

    rtol: float = 1e-9
    atol: float = 1e-13
    max_iterations: int = eqx.field(static=True, default=30)
    jacobian_every: int = eqx.field(static=True, default=1)
    refresh_iterations: int = eqx.field(static=True, default=4)

    def __check_init__(self):
        if not self.max_iterations >= 1:
            raise ValueError(f"max_iterations must be >= 1, got {self.max_iterations}")
        if not (isinstance(self.jacobian_every, int) and self.jacobian_every >= 1):
            raise ValueError(f"jacobian_every must be a positive integer number of steps, got {self.jacobian_every!r}")

    def init(self, term: AbstractPartitionedTerm, dt) -> PartitionedCoefficients:
        dt = jnp.asarray(dt, term.omega.dtype)
        if term.omega.shape[0] == 0:  # no modes: nothing to propagate
            empty = jnp.zeros((0, 2), dt.dtype)
            return PartitionedCoefficients(jnp.zeros((0, 2, 2), dt.dtype), empty, empty)
        theta = transition_matrix(term.omega, term.zeta, dt)
        cols = forcing_columns(term.omega, term.zeta, dt, 2)
        g1 = cols[..., 1]
        return PartitionedCoefficients(theta, cols[..., 0] - g1, g1)

    def init_memory(self, term, coeffs, dtype):
        """(the chord matrix, the last step's iteration count)."""
        l = term.omega.shape[0]
        return jnp.zeros((2 * l, 2 * l), dtype), jnp.array(0, jnp.int32)

    def coupling_matrix(self, term, coeffs, t, dt, start: PartitionedState, controls, args):
        """I - dG/ds at the predictor, x held (the RK4 part hardly changes the load's derivatives)."""
        f_term, f_start, (f_dt, f_coeffs, f_t, f_controls, f_args) = stop_array_gradients(
            (term, start, (dt, coeffs, t, controls, args)))
        s0 = jnp.concatenate([f_start.q + dt * f_start.v, f_start.v])
        jac = jax.jacfwd(lambda s: _modal_map(f_term, f_coeffs, f_t, f_dt, f_start, s, None, f_controls, f_args,
                                              hold=True)[0])(s0)
        return jnp.eye(s0.shape[0], dtype=s0.dtype) - jac

    def step(self, term, coeffs, k, t, dt, start, controls, memory, args, differentiable):
        lhs, last_it = memory
        if start.q.shape[0]:
            def fresh():
                return self.coupling_matrix(term, coeffs, t, dt, start, controls, args)

            if self.jacobian_every == 1:
                lhs = fresh()
            else:
                lhs = jax.lax.cond((k % self.jacobian_every == 0) | (last_it > self.refresh_iterations),
                                   fresh, lambda: lhs)
        out = self.newton_step(term, coeffs, t, dt, start, controls, lhs, args, differentiable)
        return out, (lhs, out.iterations)

    def newton_step(self, term, coeffs, t, dt, start: PartitionedState, controls, lhs, args,
                    differentiable: bool) -> PartitionedStep:
        """One step from t with the chord matrix ``lhs``."""
        k1 = term.rate(t, start.x, start.q, start.v, controls, args)[0]
        if start.q.shape[0] == 0:
            x1, aux = _advance(term, t, dt, start, k1, lambda tau: (start.q, start.v), controls, args)
            ok = jnp.all(jnp.isfinite(x1))
            return PartitionedStep(PartitionedState(x1, start.q, start.v, start.p), aux, jnp.zeros((0,), x1.dtype),
                                   jnp.array(0, jnp.int32), ok)
        l = start.q.shape[0]
        f_term, f_start, f_rest, f_lhs = stop_array_gradients((term, start, (dt, coeffs, t, controls, args, k1), lhs))
        f_dt, f_coeffs, f_t, f_controls, f_args, f_k1 = f_rest

        def g_frozen(s):
            return _modal_map(f_term, f_coeffs, f_t, f_dt, f_start, s, f_k1, f_controls, f_args)

        s0 = jnp.concatenate([f_start.q + dt * f_start.v, f_start.v])
        scale = jnp.concatenate([jnp.ones(l, s0.dtype), jnp.full(l, dt, s0.dtype)])
        _, aux0 = jax.eval_shape(g_frozen, s0)
        aux0 = jax.tree.map(lambda x: jnp.zeros(x.shape, x.dtype), aux0)

        def cond(c):
            _, it, done, _ = c
            return (it < self.max_iterations) & ~done

        def body(c):
            s, it, _, _ = c
            gs, aux = g_frozen(s)
            ds = jnp.linalg.solve(f_lhs, s - gs)
            s_new = s - ds
            done = jnp.linalg.norm(ds * scale) <= self.atol + self.rtol * jnp.linalg.norm(s_new * scale)
            return s_new, it + 1, done, aux

        s_star, iters, conv, aux = jax.lax.while_loop(
            cond, body, (s0, jnp.array(0, jnp.int32), jnp.array(False), aux0))
        s_star = jax.lax.stop_gradient(s_star)
        if differentiable:
            end, step_aux = self._implicit_end(term, coeffs, t, dt, start, k1, controls, s_star, args)
        else:
            x1, step_aux, p1 = aux  # of the last iteration (within the tolerance of s_star)
            end = PartitionedState(x1, s_star[:l], s_star[l:], p1)
        conv = conv & jnp.all(jnp.isfinite(end.q)) & jnp.all(jnp.isfinite(end.v)) & jnp.all(jnp.isfinite(end.x))
        return PartitionedStep(end, step_aux, s_star, iters, conv)

    def solved_step(self, term, coeffs, t, dt, start, controls, solution, args):
        """The step at its converged modal end state ``solution`` = (q1, q1'), by the implicit-function theorem.

        Its derivatives are those of the converged solve, ds/dp = (I - dG/ds)^-1 dG/dp with the exact
        Jacobian at ``solution`` (:meth:`newton_step` with ``differentiable`` uses it too); its value is
        one Newton update past ``solution``.
        """
        k1 = term.rate(t, start.x, start.q, start.v, controls, args)[0]
        if start.q.shape[0] == 0:
            x1, aux = _advance(term, t, dt, start, k1, lambda tau: (start.q, start.v), controls, args)
            return PartitionedState(x1, start.q, start.v, start.p), aux
        return self._implicit_end(term, coeffs, t, dt, start, k1, controls, solution, args)

    def _implicit_end(self, term, coeffs, t, dt, start, k1, controls, s_star, args):
        # implicit-function theorem: one live Newton update at the converged point, with the exact
        # Jacobian there (the chord matrix would bias the derivative)
        l = start.q.shape[0]
        s_star = jax.lax.stop_gradient(s_star)
        f_term, f_start, f_rest = stop_array_gradients((term, start, (dt, coeffs, t, controls, args, k1)))
        f_dt, f_coeffs, f_t, f_controls, f_args, f_k1 = f_rest
        exact = jnp.eye(2 * l, dtype=s_star.dtype) - jax.jacfwd(
            lambda s: _modal_map(f_term, f_coeffs, f_t, f_dt, f_start, s, f_k1, f_controls, f_args)[0])(s_star)
        gs, _ = _modal_map(term, coeffs, t, dt, start, s_star, k1, controls, args)
        s_fin = s_star - jnp.linalg.solve(exact, s_star - gs)
        _, (x1, step_aux, p1) = _modal_map(term, coeffs, t, dt, start, s_fin, k1, controls, args)
        return PartitionedState(x1, s_fin[:l], s_fin[l:], p1), step_aux


class _StateTermView(AbstractStateTerm):
    """A partitioned term under held controls as a state term (n = p - gamma(q), z = x), for :class:`ETDRK4`."""

    omega: Float[Array, " l"]
    zeta: Float[Array, " l"]
    term: AbstractPartitionedTerm
    controls: Any
    n_x: int = eqx.field(static=True)

    @property
    def n_internal(self) -> int:
        return self.n_x

    def rhs(self, t, q, v, z, p, args):
        rate, aux = self.term.rate(t, z, q, v, self.controls, args)
        return self.term.modal_load(t, z, q, v, self.controls, aux, args) - self.term.gamma(q), rate


class PartitionedETDRK4(AbstractPartitionedSolver):
    """Explicit, order 4: Cox-Matthews ETDRK4 on [q, q', x] (:class:`integrators.ETDRK4`'s stages and coefficients).

    The linear operator is the modes' exact linear block and zero for x, on which the stages reduce to
    classical RK4; the modal load and gamma(q) are the nonlinear part, evaluated at every stage.  No
    iterations: each step costs five evaluations of the term (four stages and the end state's load).
    Stable while the coupling's own rates (the load's damping of the modes, the rigid body's) keep
    dt within RK4's region; the wing's structural modes impose no limit.
    """

    def init(self, term: AbstractPartitionedTerm, dt):
        # (the coefficients depend on omega and zeta only)
        return ETDRK4().init(_StateTermView(term.omega, term.zeta, term, None, 0), jnp.asarray(dt, term.omega.dtype))

    def step(self, term, coeffs, k, t, dt, start, controls, memory, args, differentiable):
        end, aux = self.solved_step(term, coeffs, t, dt, start, controls, None, args)
        ok = jnp.all(jnp.isfinite(end.x)) & jnp.all(jnp.isfinite(end.q)) & jnp.all(jnp.isfinite(end.v))
        return PartitionedStep(end, aux, jnp.zeros((0,), end.x.dtype), jnp.array(0, jnp.int32), ok), memory

    def solved_step(self, term, coeffs, t, dt, start, controls, solution, args):
        """The explicit step (``solution`` unused: there are no unknowns)."""
        view = _StateTermView(term.omega, term.zeta, term, controls, start.x.shape[0])
        # ETDRK4 steps state terms (its ``steps_state_terms``); the base signature names the modal term only
        q1, v1, _, x1 = ETDRK4().step_with_load(view, coeffs, t, dt, start.q, start.v,  # pyright: ignore[reportArgumentType]
                                                lambda tau: jnp.zeros_like(start.q), args, state=start.x)  # load: in n
        assert x1 is not None  # a state term's internal states come back
        _, aux = term.rate(t + dt, x1, q1, v1, controls, args)
        return PartitionedState(x1, q1, v1, term.modal_load(t + dt, x1, q1, v1, controls, aux, args)), aux


def _advance(term, t, dt, start: PartitionedState, k1, modes_at, controls, args):
    """Classical RK4 of x from its first stage k1, the modes given in time by ``modes_at(tau)``.

    Stages 2-4 and the evaluation at the new state run in one loop, so the term's rate is
    traced once.  Returns (x1, aux at x1 with the modes at the end).
    """
    x0 = start.x
    coef = jnp.array([0.5, 0.5, 1.0, 0.0], x0.dtype)
    taus = jnp.array([0.5, 0.5, 1.0, 1.0], x0.dtype)
    weights = jnp.array([2.0, 2.0, 1.0, 0.0], x0.dtype)
    q_end, v_end = modes_at(1.0)
    _, aux0 = jax.eval_shape(lambda: term.rate(t + dt, x0, q_end, v_end, controls, args))
    aux0 = jax.tree.map(lambda x: jnp.zeros(x.shape, x.dtype), aux0)

    def stage(i, carry):
        k_prev, acc, _, _ = carry
        x = jnp.where(i < 3, x0 + dt * coef[i] * k_prev, x0 + dt / 6.0 * acc)
        q, v = modes_at(taus[i])
        k, aux = term.rate(t + taus[i] * dt, x, q, v, controls, args)
        return k, acc + weights[i] * k, x, aux

    _, _, x1, aux = jax.lax.fori_loop(0, 4, stage, (k1, k1, x0, aux0))
    return x1, aux


def _modal_map(term, coeffs: PartitionedCoefficients, t, dt, start: PartitionedState, s, k1, controls, args,
               hold: bool = False):
    """G(s): the modal end state that results from assuming s; also (x1, aux, p1) on the way.

    ``hold``: x stays at its start (the coupling Jacobian's map).
    """
    l = start.q.shape[0]
    q1, v1 = s[:l], s[l:]

    def modes_at(tau):
        return (1 - tau) * start.q + tau * q1, (1 - tau) * start.v + tau * v1

    if hold:
        x1 = start.x
        _, aux = term.rate(t + dt, x1, q1, v1, controls, args)
    else:
        x1, aux = _advance(term, t, dt, start, k1, modes_at, controls, args)
    p1 = term.modal_load(t + dt, x1, q1, v1, controls, aux, args)
    n0 = start.p - term.gamma(start.q)
    n1 = p1 - term.gamma(q1)
    qn, vn = coeffs.propagate(start.q, start.v, n0, n1)
    return jnp.concatenate([qn, vn]), (x1, aux, p1)


class PartitionedSolution(eqx.Module):
    """A run of :func:`integrate_partitioned`: per step (leading axis T) and at the end.

    ``records``: the term's :meth:`~AbstractPartitionedTerm.record` at each step's end;
    ``controller_states``: the controller state at each step's start; ``iterations`` and
    ``converged``: the coupling Newton's (frozen steps count as converged); ``frozen``: the step
    kept its start (the freeze rule); ``result``/``first_failure``: the first step that did not
    converge or turned non-finite (-1 if none); ``state``/``controller_state``: at the end.
    """

    ts: Float[Array, " T"]
    records: Any
    controller_states: Any
    iterations: Int[Array, " T"]
    converged: Bool[Array, " T"]
    frozen: Bool[Array, " T"]
    state: PartitionedState
    controller_state: Any
    result: RESULTS
    first_failure: Int[Array, ""]


class PartitionedRun(eqx.Module):
    """One run of :func:`integrate_partitioned` as a value: its step, and the scan the adjoints differentiate.

    The carry from step to step is (state, controller state, frozen so far, the solver's memory);
    step k starts at t0 + k dt.
    """

    solver: AbstractPartitionedSolver
    term: AbstractPartitionedTerm
    controller: AbstractController
    coeffs: Any
    t0: Float[Array, ""]
    dt: Float[Array, ""]
    args: Any
    n_steps: int = eqx.field(static=True)
    differentiable: bool = eqx.field(static=True, default=False)
    progress: bool = eqx.field(static=True, default=False)

    def initial_carry(self, state0: PartitionedState, c0):
        return (state0, c0, jnp.array(False), self.solver.init_memory(self.term, self.coeffs, state0.x.dtype))

    def step(self, carry, k):
        """(next carry, the step's outputs (record, controller state before, iterations, converged, frozen, finite),
        the step's solution)."""
        start, c_before, stopped, memory = carry
        t = self.t0 + k * self.dt
        controls, c_after = self.controller(t, self.dt, start, c_before, self.args)
        out, memory = self.solver.step(self.term, self.coeffs, k, t, self.dt, start, controls, memory, self.args,
                                       self.differentiable)
        kept, c_kept, frozen, record = self._settle(t, start, c_before, c_after, controls, out.end, out.aux, stopped)
        if self.progress:
            progress_callback(k, self.n_steps)
        end = out.end
        finite = jnp.all(jnp.isfinite(end.x)) & jnp.all(jnp.isfinite(end.q)) & jnp.all(jnp.isfinite(end.v))
        outputs = (record, c_before, out.iterations, out.converged, frozen, finite)
        return (kept, c_kept, frozen, memory), outputs, out.solution

    def solved_step(self, k, start: PartitionedState, c_before, solution, frozen):
        """Step k at its converged ``solution`` (the solver's ``solved_step``) with the run's ``frozen`` flag:
        (kept state, controller state after, record, controller state before), what a reverse pass differentiates."""
        t = self.t0 + k * self.dt
        controls, c_after = self.controller(t, self.dt, start, c_before, self.args)
        end, aux = self.solver.solved_step(self.term, self.coeffs, t, self.dt, start, controls, solution, self.args)
        kept, c_kept, _, record = self._settle(t, start, c_before, c_after, controls, end, aux, frozen)
        return kept, c_kept, record, c_before

    def _settle(self, t, start, c_before, c_after, controls, end, aux, stopped):
        """The freeze rule: (kept state, kept controller state, frozen, record)."""
        c_after, freeze = self.controller.settle(t + self.dt, end, aux, c_before, c_after, self.args)
        frozen = stopped | freeze
        kept = jax.tree.map(lambda a, b: jnp.where(frozen, a, b), start, end)
        c_kept = jax.tree.map(lambda a, b: jnp.where(frozen, a, b), c_before, c_after)
        return kept, c_kept, frozen, self.term.record(t + self.dt, kept, aux, controls, self.args)

    def scan(self, carry0, ks, *, checkpoint: bool = False):
        """The steps ``ks`` from ``carry0``: (last carry, stacked outputs); ``checkpoint``: rematerialise each
        step in reverse mode."""
        def step(carry, k):
            return self.step(carry, k)[:2]

        if checkpoint:  # (of a plain function: jax.checkpoint hashes a bound method's module)
            step = jax.checkpoint(step)
        return jax.lax.scan(step, carry0, ks)


def integrate_partitioned(
    term: AbstractPartitionedTerm,
    solver: AbstractPartitionedSolver | None = None,
    *,
    state0: PartitionedState,
    dt,
    n_steps: int,
    controller: AbstractController,
    t0=0.0,
    args: Any = None,
    adjoint: AbstractAdjoint | None = None,
    progress: bool = False,
) -> PartitionedSolution:
    """``n_steps`` fixed steps dt from ``state0`` at ``t0`` (module docstring); one case, ``jax.vmap`` for more.

    ``solver``: :class:`PartitionedCacciolaMuscolino` (the default) or :class:`PartitionedETDRK4`.
    ``controller`` sets the controls before each step (:class:`ConstantController` for fixed
    ones).  ``adjoint``: None forms no derivatives through the modal solve (the iterations' result,
    a smaller program); :class:`CheckpointAdjoint` differentiates each step by the
    implicit-function theorem and autodiff through the scan (``checkpoint=True`` rematerialises
    each step in reverse mode); :class:`DiscreteAdjoint` runs a reverse pass of its own (reverse mode
    only): the forward run keeps the carry at the start of each of about sqrt(n_steps) blocks of steps,
    the reverse pass re-runs a block from there and goes back through it, one vector-Jacobian product of
    the solver's ``solved_step`` (with the controller, the freeze rule and the record) per step, at the
    step's converged unknowns (the implicit-function theorem, never through the iterations).  Memory:
    O(sqrt(n_steps)) steps' states besides the outputs, where autodiff through the scan keeps every step's.
    """
    solver = PartitionedCacciolaMuscolino() if solver is None else solver
    if not isinstance(term, AbstractPartitionedTerm):
        raise TypeError(f"term must be an integrators.AbstractPartitionedTerm, got {type(term).__name__}")
    if not isinstance(solver, AbstractPartitionedSolver):
        raise TypeError(f"solver must be an integrators.AbstractPartitionedSolver (PartitionedCacciolaMuscolino(), "
                        f"PartitionedETDRK4()), got {type(solver).__name__}")
    if not isinstance(controller, AbstractController):
        raise TypeError(f"controller must be an integrators.AbstractController, got {type(controller).__name__}")
    if adjoint is not None and not isinstance(adjoint, (CheckpointAdjoint, DiscreteAdjoint)):
        raise TypeError(f"adjoint must be None, CheckpointAdjoint() or DiscreteAdjoint(), got {adjoint!r}")
    if isinstance(adjoint, DiscreteAdjoint) and adjoint.store_substeps:
        raise ValueError("adjoint=DiscreteAdjoint(store_substeps=True) is not available for integrate_partitioned: "
                         "its reverse pass re-runs each block of steps from the block's start")
    if not (isinstance(n_steps, int) and n_steps >= 1):
        raise ValueError(f"n_steps must be a positive integer, got {n_steps!r}")
    if not isinstance(dt, Tracer) and not bool(np.all(np.asarray(dt) > 0)):
        raise ValueError(f"dt must be > 0, got {dt}")
    l = term.omega.shape[0]
    for name in ("q", "v", "p"):
        if getattr(state0, name).shape != (l,):
            raise ValueError(f"state0.{name} must have the shape (l,) = {(l,)} of term.omega, "
                             f"got {getattr(state0, name).shape}")
    if state0.x.ndim != 1:
        raise ValueError(f"state0.x must be one-dimensional (m,), got the shape {state0.x.shape}")
    dtype = state0.x.dtype
    dt = jnp.asarray(dt, dtype)
    t0 = jnp.asarray(t0, dtype)
    coeffs = solver.init(term, dt)
    c0 = controller.init(t0, state0, args)
    if isinstance(adjoint, DiscreteAdjoint):
        run = PartitionedRun(solver, term, controller, coeffs, t0, dt, args, n_steps, False, progress)
        end, c_end, outputs = discrete_partitioned(run, state0, c0)
    else:
        run = PartitionedRun(solver, term, controller, coeffs, t0, dt, args, n_steps, adjoint is not None, progress)
        (end, c_end, _, _), outputs = run.scan(run.initial_carry(state0, c0), jnp.arange(n_steps),
                                               checkpoint=adjoint is not None and adjoint.checkpoint)
    records, c_states, iterations, converged, frozen, finite = outputs
    ts = t0 + jnp.arange(n_steps) * dt + dt
    bad = ~converged & ~frozen
    first = jnp.where(jnp.any(bad), jnp.argmax(bad), -1)
    kind = where_results(finite[jnp.maximum(first, 0)], RESULTS.newton_not_converged, RESULTS.nonfinite_state)
    result = where_results(first < 0, RESULTS.successful, kind)
    return PartitionedSolution(ts, records, c_states, iterations, converged | frozen, frozen, end, c_end, result,
                               first)
