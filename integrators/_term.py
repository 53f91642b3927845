"""What is being integrated: q'' + 2 zeta omega q' + omega^2 q = p(t) + force(t, q, args).

The linear part (omega, zeta) is propagated exactly by the solvers; ``force`` is
everything else that depends on the state (for a modal ROM: minus the
polynomial restoring force gamma(q)).  ``p(t)`` is a known load given as samples
(piecewise linear in time), passed separately to :func:`integrators.integrate`.
"""


import abc
from collections.abc import Callable
from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float


class AbstractModalTerm(eqx.Module):
    """Diagonal second-order system with a state-dependent modal force.

    Subclasses provide ``omega`` (rad/s) and ``zeta`` (each shape (l,)) as fields
    or properties, and ``force``.
    """

    omega: eqx.AbstractVar[Float[Array, " l"]]
    zeta: eqx.AbstractVar[Float[Array, " l"]]

    @abc.abstractmethod
    def force(self, t, q: Float[Array, " l"], args: Any) -> Float[Array, " l"]:
        """State-dependent modal force (added to the right-hand side)."""

    def jacobian(self, t, q, args) -> Float[Array, "l l"]:
        """d force / d q; autodiff by default, override with a closed form."""
        return jax.jacfwd(lambda x: self.force(t, x, args))(q)

    def force_and_jacobian(self, t, q, args):
        """(force, d force/dq) at one point; override when both come cheaper together."""
        return self.force(t, q, args), self.jacobian(t, q, args)

    def force_at_points(self, ts, qs: Float[Array, "k l *batch"], args) -> Float[Array, "k l *batch"]:
        """The force at k points (ts[i], qs[i]) at once.

        One call per point by default.  A term whose force accepts extra axes between
        the modes and the cases may override it with a single call: the discrete
        adjoint then forms the force parameters' cotangents over a save interval in
        one product (one reduce over the cases per interval, not one per step).
        """
        return jnp.stack([self.force(ts[i], qs[i], args) for i in range(qs.shape[0])])

    def nonlinear_force_at_points(self, ts, qs_nl, args):
        """:meth:`nonlinear_force` at k points at once (see :meth:`force_at_points`)."""
        return jnp.stack([self.nonlinear_force(ts[i], qs_nl[i], args) for i in range(qs_nl.shape[0])])

    @property
    def is_linear(self) -> bool:
        return False

    @property
    def nonlinear_modes(self) -> tuple[int, ...] | None:
        """Modes the force acts on and depends on (None: all).

        A term whose force is zero outside these modes and depends only on their
        q may say so: the implicit solve then has len(nonlinear_modes) unknowns.
        """
        return None

    def nonlinear_force(self, t, q_nl, args):
        """The force on ``nonlinear_modes`` from their coordinates ``q_nl`` alone.

        By the contract of ``nonlinear_modes`` the other modes neither feel the force nor
        change it, so they are set to zero here; override to skip the embedding.
        """
        idx = np.asarray(self.nonlinear_modes)
        return self.force(t, self._embed(q_nl), args)[idx]

    def nonlinear_force_and_jacobian(self, t, q_nl, args):
        """(force, d force/dq) restricted to ``nonlinear_modes`` (see :meth:`nonlinear_force`)."""
        idx = np.asarray(self.nonlinear_modes)
        f, j = self.force_and_jacobian(t, self._embed(q_nl), args)
        return f[idx], j[np.ix_(idx, idx)]

    def _embed(self, q_nl):
        idx = np.asarray(self.nonlinear_modes)
        return jnp.zeros((self.omega.shape[0],) + q_nl.shape[1:], q_nl.dtype).at[idx].set(q_nl)


class LinearModalTerm(AbstractModalTerm):
    """No state-dependent force: the transition-matrix step is then exact."""

    omega: Float[Array, " l"]
    zeta: Float[Array, " l"]

    def force(self, t, q, args):
        return jnp.zeros_like(q)

    def jacobian(self, t, q, args):
        return jnp.zeros(q.shape + q.shape, q.dtype)

    @property
    def is_linear(self) -> bool:
        return True


class ModalTerm(AbstractModalTerm):
    """A term from a plain function ``force_fn(t, q, args)`` (optionally its Jacobian)."""

    omega: Float[Array, " l"]
    zeta: Float[Array, " l"]
    force_fn: Callable = eqx.field(static=True)
    jacobian_fn: Callable | None = eqx.field(static=True, default=None)
    acts_on: tuple[int, ...] | None = eqx.field(static=True, default=None)

    def force(self, t, q, args):
        return self.force_fn(t, q, args)

    def jacobian(self, t, q, args):
        if self.jacobian_fn is None:
            return super().jacobian(t, q, args)
        return self.jacobian_fn(t, q, args)

    @property
    def nonlinear_modes(self):
        return self.acts_on


class AbstractStateTerm(eqx.Module):
    """q'' + 2 zeta omega q' + omega^2 q = n(t, q, q', z, p),   z' = r(t, q, q', z, p).

    For forces a modal term cannot express: velocity-dependent ones (damping, friction),
    internal states z with their own rates (a hysteretic joint's Bouc-Wen variable, an
    aerodynamic lag state) and a mass matrix that couples the modes (added mass: n then
    holds M^-1 (...) less the linear part, the load p included).  ``rhs`` returns (n, r):
    n is everything beyond the exactly propagated linear part, the known load p included.

    Both solvers step these through :func:`integrators.integrate`: :class:`integrators.ETDRK4`
    (explicit, z in the same stages, order 4) and :class:`integrators.CacciolaMuscolino` (implicit,
    order 2: the term as an :class:`integrators.AbstractCoupledTerm` whose rigid coordinates have the
    rates z, so z takes the trapezoidal rule and Newton solves for (z'_1, n_1) at the end of each step;
    see ``integrators._state_coupled``).  Subclasses provide ``omega``, ``zeta``, ``n_internal`` (the
    size of z) and ``rhs``.
    """

    omega: eqx.AbstractVar[Float[Array, " l"]]
    zeta: eqx.AbstractVar[Float[Array, " l"]]

    @property
    @abc.abstractmethod
    def n_internal(self) -> int:
        """The number of internal states z (0 for a force of q and q' alone)."""

    @abc.abstractmethod
    def rhs(self, t, q: Float[Array, " l *batch"], v: Float[Array, " l *batch"], z: Float[Array, " m *batch"],
            p: Float[Array, " l *batch"], args: Any) -> tuple[Float[Array, " l *batch"], Float[Array, " m *batch"]]:
        """(n, z'): the modal right-hand side beyond the linear part (load included) and the internal rates."""


class StateTerm(AbstractStateTerm):
    """A state term from a plain function ``rhs_fn(t, q, v, z, p, args) -> (n, z')``."""

    omega: Float[Array, " l"]
    zeta: Float[Array, " l"]
    rhs_fn: Callable = eqx.field(static=True)
    internal: int = eqx.field(static=True, default=0)

    @property
    def n_internal(self) -> int:
        return self.internal

    def rhs(self, t, q, v, z, p, args):
        return self.rhs_fn(t, q, v, z, p, args)

