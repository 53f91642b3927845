"""A state term stepped by the papers' implicit scheme: the internal states as rates of coupled coordinates.

An :class:`integrators.AbstractStateTerm` (q'' + 2 zeta omega q' + omega^2 q = n(t, q, q', z, p),
z' = r(t, q, q', z, p)) is an :class:`integrators.AbstractCoupledTerm` once its internal states z are
taken as the rates of m auxiliary coordinates w (w' = z, so w'' = z' = r).  The coupled step's
trapezoidal rule on w'' is then the trapezoidal rule for z, z1 = z0 + dt/2 (r0 + r1), the modes take
the Cacciola-Muscolino step on N = n, and the equations at the end of the step are

    w''_1 - r(t1, q1, q1', z1, p1) = 0,    N_1 - n(t1, q1, q1', z1, p1) = 0,

solved by :func:`integrators.integrate_coupled`'s Newton on y = (w''_1, N_1) and differentiated by its
adjoints.  Second order in dt; exact for the linear modal part under loads linear between steps.  The
coordinates w themselves are never used.
"""

from collections.abc import Callable

import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import Array, Float

from ._adjoint import AbstractAdjoint
from ._coupled import AbstractCoupledTerm, CoupledCacciolaMuscolino, CoupledState, integrate_coupled
from ._solver import CacciolaMuscolino
from ._term import AbstractStateTerm
from ._tree import float_arrays


class StateAsCoupledTerm(AbstractCoupledTerm):
    """A state term's equations at the end of a coupled step; z is the coupled state's rate ``zd``.

    ``rhs_fn`` is the state term's ``rhs`` closure-converted (what it closes over becomes an input of
    the run, so Newton's frozen copy stops its derivatives and a custom VJP sees it).  The load p(t) is
    either ``loads`` (samples at t0 + k dt_save, linear in between) or ``load_fn(t, args)``.
    """

    omega: Float[Array, " l *batch"]
    zeta: Float[Array, " l *batch"]
    rhs_fn: Callable
    loads: Float[Array, "T l *cases"] | None  # (omega may lack the case axes)
    load_fn: Callable | None
    t0: Float[Array, ""]
    dt_save: Float[Array, ""]
    m: int = eqx.field(static=True)
    scale: float = eqx.field(static=True, default=1.0)

    @property
    def n_rigid(self) -> int:
        return self.m

    def update_scale(self, args):
        return self.scale

    def load(self, t, args, shape):
        """p(t), shaped (l, *cases) as the modal state."""
        if self.loads is None:
            assert self.load_fn is not None  # one of the two, by construction
            p = self.load_fn(t, args)
        else:
            s = (t - self.t0) / self.dt_save
            # the sample interval holding t (either neighbour at a sample time: the interpolant is continuous)
            i = jnp.clip(jnp.floor(jax.lax.stop_gradient(s)), 0, self.loads.shape[0] - 2).astype(jnp.int32)
            pa = jax.lax.dynamic_index_in_dim(self.loads, i, keepdims=False)
            pb = jax.lax.dynamic_index_in_dim(self.loads, i + 1, keepdims=False)
            p = pa + (s - i.astype(s.dtype)) * (pb - pa)
        return jnp.broadcast_to(jnp.asarray(p, self.omega.dtype), shape)

    def rhs(self, t, q, v, z, args):
        """(n, z') at (t, q, v, z) under the load at t."""
        return self.rhs_fn(t, q, v, z, self.load(t, args, q.shape), args)

    def residual(self, t, end: CoupledState, coeffs, args):
        n, r = self.rhs(t, end.q, end.v, end.zd, args)
        return jnp.concatenate([end.zdd - r, end.n - n])


def _saved(end: CoupledState, observed):
    return end.q, end.v, end.zd


def state_term_loop(solver: CacciolaMuscolino, term: AbstractStateTerm, q0, v0, z0, loads, *, load_fn, args, t0,
                    dt_save, substeps: int, n_intervals: int, progress: bool, adjoint: AbstractAdjoint):
    """:func:`integrators.integrate`'s loop for a state term under Cacciola-Muscolino, through the coupled step.

    Returns per save interval end, as :meth:`AbstractAdjoint.loop`: (q, v, max iterations, all converged,
    max residual, finite, z).  The Newton settings follow ``solver``: its ``rtol`` and ``max_iterations``,
    its ``atol`` as the absolute part of the update test (||dy|| <= atol + rtol ||y||, y = (z', n)).
    """
    dtype = q0.dtype
    args = float_arrays(args)  # (a closure-converted function takes a Python float for a static argument)
    rhs_fn = eqx.filter_closure_convert(term.rhs, t0, q0, v0, z0, jnp.zeros_like(q0), args)
    closed_load = None if load_fn is None else eqx.filter_closure_convert(load_fn, t0, args)
    rtol = max(solver.rtol, 8 * float(jnp.finfo(dtype).eps))
    coupled_term = StateAsCoupledTerm(term.omega, term.zeta, rhs_fn, loads, closed_load, t0, dt_save,
                                      term.n_internal, solver.atol / rtol)
    # the start is consistent by construction: its rates and modal load are the term's right-hand side there
    n0, r0 = coupled_term.rhs(t0, q0, v0, z0, args)
    state0 = CoupledState(jnp.zeros_like(z0), z0, jnp.broadcast_to(r0, z0.shape), q0, v0,
                          jnp.broadcast_to(n0, q0.shape))
    coupled = CoupledCacciolaMuscolino(rtol=solver.rtol, max_iterations=solver.max_iterations)
    _, _, records, flags = integrate_coupled(
        coupled_term, coupled, state0=state0, dt=dt_save / substeps, n_saves=n_intervals, save_every=substeps,
        t0=t0, args=args, record=_saved, progress=progress, adjoint=adjoint)
    per_save = flags.saves
    assert records is not None and per_save is not None  # (kept with a record; the scan fills the flags)
    qs, vs, zs = records
    finite = jnp.all(jnp.isfinite(qs), axis=1) & jnp.all(jnp.isfinite(vs), axis=1)
    return qs, vs, per_save.max_iterations, per_save.ok, per_save.max_residual, finite, zs
