"""Simulation of a ModalROM under physical loads: the bridge to ``integrators``."""

from __future__ import annotations

from typing import Any, Optional

import equinox as eqx
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

import integrators as itg

from . import _polynomial as poly
from ._model import ModalROM


class ROMTerm(itg.AbstractModalTerm):
    """The ROM as an integrator term: force(q) = -gamma(q) (closed-form Jacobian).

    For up to ``DENSE_MAX_MODES`` nonlinear modes -- and, with coefficients shared by all
    cases, up to ``SHARED_DENSE_MAX_MODES`` -- the polynomial is also held as dense
    symmetric derivative tensors, so each Newton iteration gets the force and
    its Jacobian from one contraction (no gathers/scatters, which XLA vectorises
    poorly across a batch; a matrix product for shared coefficients).
    ``dense=True/False`` overrides that choice (the same numbers either way).
    """

    model: ModalROM
    ja: Optional[Array] = None
    jb: Optional[Array] = None

    def __init__(self, model: ModalROM, dense: Optional[bool] = None):
        self.model = model
        per_case = any(c is not None and c.ndim > 2 for c in (model.quadratic, model.cubic))
        if dense is None:
            dense = poly.use_dense_tensors(model.n_nonlinear, per_case)
        if not model.is_linear and dense:
            self.ja, jb = model.jacobian_tensors()
            self.jb = None if jb is None else poly.pair_reduced_cubic(jb)
        else:
            self.ja = self.jb = None

    def force_and_jacobian(self, t, q, args):
        m = self.model.n_nonlinear
        f, j = self.nonlinear_force_and_jacobian(t, q[:m], args)
        if m < q.shape[0]:
            l = q.shape[0]
            f = jnp.zeros_like(q).at[:m].set(f)
            j = jnp.zeros((l, l) + q.shape[1:], q.dtype).at[:m, :m].set(j)
        return f, j

    # The modes the polynomial acts on are the first n_nonlinear: the solvers work on those alone.
    def nonlinear_force(self, t, q_nl, args):
        return -poly.gamma_first(self.model.quadratic, self.model.cubic, q_nl)

    def nonlinear_force_and_jacobian(self, t, q_nl, args):
        if self.ja is None and self.jb is None:
            return (self.nonlinear_force(t, q_nl, args),
                    -poly.gamma_jacobian_first(self.model.quadratic, self.model.cubic, q_nl))
        g, j = poly.gamma_and_jacobian_dense(self.ja, self.jb, q_nl)
        return -g, -j

    # The polynomial takes extra axes between modes and cases, and no time: k points in one call.
    def force_at_points(self, ts, qs, args):
        return jnp.moveaxis(self.force(None, jnp.moveaxis(qs, 0, 1), args), 1, 0)

    def nonlinear_force_at_points(self, ts, qs_nl, args):
        return jnp.moveaxis(self.nonlinear_force(None, jnp.moveaxis(qs_nl, 0, 1), args), 1, 0)

    @property
    def nonlinear_modes(self):
        m = self.model.n_nonlinear
        return None if m in (0, self.model.n_modes) else tuple(range(m))

    @property
    def omega(self):
        return self.model.omega

    @property
    def zeta(self):
        return self.model.zeta

    def force(self, t, q, args):
        return -self.model.gamma(q)

    def jacobian(self, t, q, args):
        return -self.model.gamma_jacobian(q)

    @property
    def is_linear(self) -> bool:
        return self.model.is_linear


class Response(eqx.Module):
    """Physical and modal response at the sample times."""

    t: Float[Array, " T"]
    y: Float[Array, "T n"]
    q: Float[Array, "T l"]
    v: Float[Array, "T l"]
    solution: itg.Solution

    @property
    def result(self):
        return self.solution.result


def get_solver(method) -> itg.AbstractModalSolver:
    """A solver from a name (``cacciola-muscolino``, ``etdrk4``) or an instance."""
    if isinstance(method, itg.AbstractModalSolver):
        return method
    try:
        return itg.SOLVERS[method]()
    except KeyError:
        raise ValueError(f"unknown method {method!r}; choose one of {sorted(itg.SOLVERS)}") from None


def simulate(
    model: ModalROM,
    forces: Float[Array | np.ndarray, "T n"],
    dt: float,
    *,
    substeps: int = 1,
    method="cacciola-muscolino",
    q0=None,
    v0=None,
    throw: bool = True,
    checkpoint: bool = True,
    progress: bool = False,
    args: Any = None,
) -> Response:
    """Simulate from (q0, v0) (rest by default) under physical forces.

    ``forces[k, i]`` is the force in N at DOF ``model.dofs[i]`` at time k*dt,
    linear between samples; each interval is split into ``substeps`` steps.
    """
    forces = jnp.asarray(forces)
    if forces.ndim != 2 or forces.shape[1] != model.n_dofs:
        raise ValueError(
            f"forces must have shape (n_samples, {model.n_dofs}) with columns {list(model.dofs)}, got {forces.shape}"
        )
    loads = model.modal_load(forces.astype(model.omega.dtype))
    sol = itg.integrate(
        ROMTerm(model),
        get_solver(method),
        loads=loads,
        dt_save=dt,
        q0=q0,
        v0=v0,
        substeps=substeps,
        args=args,
        throw=throw,
        checkpoint=checkpoint,
        progress=progress,
    )
    return Response(sol.ts, model.displacement(sol.q), sol.q, sol.v, sol)


def simulate_many(model: ModalROM, forces: Float[Array, "B T n"], dt: float, **kwargs) -> Response:
    """Batch of load cases on one model, batch-native and split over all local devices.

    ``forces`` is (B, T, n_dof); the result's y, q, v are (B, T, ...), and the
    solver diagnostics per case are batch-first too.  Internally the cases run
    on the trailing axis of one integration (see :func:`integrators.integrate`).
    """
    kwargs.setdefault("throw", False)
    forces = jnp.asarray(forces)
    if forces.ndim != 3 or forces.shape[2] != model.n_dofs:
        raise ValueError(
            f"forces must have shape (n_cases, n_samples, {model.n_dofs}) with columns {list(model.dofs)}, got {forces.shape}"
        )
    solver = get_solver(kwargs.pop("method", "cacciola-muscolino"))
    q0 = kwargs.pop("q0", None)
    v0 = kwargs.pop("v0", None)
    loads = jnp.einsum("btn,nl->tlb", forces.astype(model.omega.dtype), model.phi)

    def run(cases, m):
        lds, qa, va = cases
        return itg.integrate(ROMTerm(m), solver, loads=lds, dt_save=dt, q0=qa, v0=va, **kwargs)

    l, b = model.n_modes, forces.shape[0]
    qa = jnp.zeros((l, b), loads.dtype) if q0 is None else jnp.broadcast_to(jnp.asarray(q0, loads.dtype).T, (l, b))
    va = jnp.zeros((l, b), loads.dtype) if v0 is None else jnp.broadcast_to(jnp.asarray(v0, loads.dtype).T, (l, b))
    sol = itg.shard_cases(run)((loads, qa, va), model)
    q = jnp.moveaxis(sol.q, -1, 0)  # (B, T, l)
    v = jnp.moveaxis(sol.v, -1, 0)
    per_case = lambda x: jnp.moveaxis(x, -1, 0)  # noqa: E731
    # the save times carry no case axis: rebuild them rather than take the devices' concatenation
    ts = jnp.asarray(kwargs.get("t0", 0.0), loads.dtype) + jnp.arange(loads.shape[0], dtype=loads.dtype) * dt
    # the cases first, the layout jax.vmap(integrate) returns (a transformed pytree, not a new construction)
    sol = eqx.tree_at(lambda s: (s.ts, s.q, s.v, s.newton_iterations, s.converged, s.residual), sol,
                      (ts, q, v, per_case(sol.newton_iterations), per_case(sol.converged), per_case(sol.residual)))
    return Response(ts, q @ model.phi.T, q, v, sol)
