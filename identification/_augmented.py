"""Free-run simulation of a ROM with extra forces that depend on y, v and a at a DOF.

Velocity- and acceleration-dependent laws (damping, friction, added mass) and
hysteretic ones (an internal state z) are ``integrators.AbstractStateTerm``s,
stepped by ``integrators.ETDRK4`` through ``integrators.integrate`` (z in the
same stages as the modal state); the linear part of every mode is propagated
exactly.

Added mass (``mass_change``) is resolved in closed form at every stage:
(I + sum_e m_e phi_e^T phi_e) q'' = phi^T f - 2 zeta omega q' - omega^2 q - gamma(q) + sum_e phi_e^T f_e.

Everything is a pure function of arrays (jit/vmap/jacfwd-ready); the DOF of an
extra force enters only through its mode-shape row, so a batch of candidate
DOFs is a ``vmap`` over rows.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import cast

import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import Array, Float

import integrators as itg
import rom


def added_mass_matrix(omega, laws, values, rows):
    """I + sum_e m_e phi_e^T phi_e over the laws with an added mass (``mass_change``); None without one."""
    specs = [rom.get_law(name) for name in laws]
    masses = [v[s.added_mass_index] if s.added_mass_index is not None else None for s, v in zip(specs, values)]
    if all(m is None for m in masses):
        return None
    mass = jnp.eye(omega.shape[0], dtype=omega.dtype)
    for m, r in zip(masses, rows):
        if m is not None:
            mass = mass + m * jnp.outer(r, r)
    return mass


def modal_rhs_fn(omega, zeta, gamma_fn, laws, values, rows, smoothing, dt, mass=None):
    """n(q, v, z, p) -> (n, z') such that q'' = -2 zeta omega v - omega^2 q + n (load p included).

    ``laws``/``smoothing``: tuples of law names / widths (static); ``values``: tuple
    of parameter vectors; ``rows``: (E, l) mode-shape rows at the force DOFs;
    ``z`` (E,): the internal states of the forces (used by hysteretic laws, whose
    rate is ``z'``; 0 for the others).  ``mass``: :func:`added_mass_matrix`, if already formed.
    """
    specs = [rom.get_law(name) for name in laws]
    if mass is None:
        mass = added_mass_matrix(omega, laws, values, rows)
    has_mass = mass is not None

    def rhs(q, v, z, p):
        lin = -2.0 * zeta * omega * v - omega**2 * q
        total = p - gamma_fn(q)
        rates = []
        for i, (spec, val, r, eps) in enumerate(zip(specs, values, rows, smoothing)):
            if spec.state_rate is not None:
                total = total + r * spec.force(val, jnp.dot(r, q), z[i], eps, 0.0)
                rates.append(spec.state_rate(val, z[i], jnp.dot(r, v)))
                continue
            rates.append(jnp.zeros((), q.dtype))
            if spec.name == "mass_change" or spec.name == "none":
                continue
            dt_mass = jnp.dot(r, r) * dt
            total = total + r * spec.force(val, jnp.dot(r, q), jnp.dot(r, v), eps, dt_mass)
        zdot = jnp.stack(rates) if rates else jnp.zeros(0, q.dtype)
        if has_mass:
            acc = jnp.linalg.solve(mass, lin + total)
            return acc - lin, zdot
        return total, zdot

    return rhs


class NamedLawTerm(itg.AbstractStateTerm):
    """The ROM's modal equation with named extra-force laws (``rom.get_law``) at their DOFs.

    ``rows`` (E, l): mode-shape rows at the force DOFs; ``values``: one parameter vector per law;
    z (E,): the laws' internal states (hysteretic laws; 0 for the others).  ``dt``: the step,
    friction's stability floor (see ``rom._extra_forces``).
    """

    omega: Float[Array, " l"]
    zeta: Float[Array, " l"]
    gamma_fn: Callable
    values: tuple
    rows: Float[Array, "e l"]
    dt: Float[Array, ""]
    mass: Float[Array, "l l"] | None  # added-mass matrix, formed once (None without an added mass)
    laws: tuple[str, ...] = eqx.field(static=True)
    smoothing: tuple[float, ...] = eqx.field(static=True)

    @property
    def n_internal(self) -> int:
        return len(self.laws)

    def rhs(self, t, q, v, z, p, args):
        return modal_rhs_fn(self.omega, self.zeta, self.gamma_fn, self.laws, self.values, self.rows, self.smoothing,
                            self.dt, self.mass)(q, v, z, p)


def integrate_augmented(omega, zeta, gamma_fn, laws, values, rows, smoothing, loads, dt_save,
                        substeps: int = 1, q0=None, v0=None, return_z: bool = False, *,
                        solver: itg.AbstractModalSolver | None = None, adjoint: itg.AbstractAdjoint | None = None):
    """(q, v) at the save times under modal loads (T, l) linear between samples.

    The internal states z (E,) of hysteretic laws start at 0; ``return_z`` adds them, (T, E),
    to the result.  A diverging run is not raised here (``simulate_augmented`` checks).
    ``solver``: :class:`integrators.ETDRK4` (default, explicit) or :class:`integrators.CacciolaMuscolino`
    (implicit; the laws' internal states by the trapezoidal rule); ``adjoint``: how reverse mode goes
    through the run (:class:`integrators.CheckpointAdjoint` by default, :class:`integrators.DiscreteAdjoint`
    for ``jax.grad`` of long records).
    """
    rows = jnp.asarray(rows)
    term = NamedLawTerm(omega, zeta, gamma_fn, tuple(values), rows, jnp.asarray(dt_save / substeps),
                        added_mass_matrix(omega, laws, values, rows), tuple(laws), tuple(smoothing))
    sol = itg.integrate(term, itg.ETDRK4() if solver is None else solver, loads=loads, dt_save=dt_save,
                        substeps=substeps, q0=q0, v0=v0, throw=False, adjoint=adjoint)
    return (sol.q, sol.v, sol.z) if return_z else (sol.q, sol.v)


class AugmentedResponse(eqx.Module):
    """Physical and modal response of an augmented ROM at the sample times."""

    t: Float[Array, " T"]
    y: Float[Array, "T n"]
    q: Float[Array, "T l"]
    v: Float[Array, "T l"]
    finite: bool = eqx.field(static=True, default=True)
    a: Float[Array, "T n"] | None = None  # physical accelerations from the equation of motion
    z: Float[Array, "T e"] | None = None  # internal states of the extra forces (hysteretic laws; 0 otherwise)


def simulate_augmented(augmented, forces, dt: float, *, substeps: int = 1, q0=None, v0=None,
                       throw: bool = True, solver: itg.AbstractModalSolver | None = None,
                       adjoint: itg.AbstractAdjoint | None = None) -> AugmentedResponse:
    """Free-run an ``rom.AugmentedROM`` (or a plain ``rom.ModalROM``) from rest.

    ``forces`` (T, n_dof) N at ``model.dofs``, linear between samples of step dt.
    A non-finite response raises with ``throw=True`` (else ``finite`` is False).
    ``solver`` and ``adjoint`` as for :func:`integrate_augmented`.
    """
    if isinstance(augmented, rom.ModalROM):
        augmented = rom.AugmentedROM(augmented)
    model = augmented.model
    forces = jnp.asarray(forces, model.omega.dtype)
    if forces.ndim != 2 or forces.shape[1] != model.n_dofs or forces.shape[0] < 2:
        raise ValueError(
            f"forces must have shape (n_samples >= 2, {model.n_dofs}) with columns {list(model.dofs)}, "
            f"got {forces.shape}"
        )
    if not (dt > 0):
        raise ValueError(f"dt must be > 0 s, got {dt!r}")
    if not isinstance(substeps, int) or substeps < 1:
        raise ValueError(f"substeps must be a positive integer, got {substeps!r}")
    ef = augmented.extra_forces
    laws = tuple(e.law for e in ef)
    values = tuple(e.values for e in ef)
    smoothing = tuple(e.smoothing for e in ef)
    q, v, z = _integrate_jit(model.omega, model.zeta, model, laws, values, augmented.phi_rows(), smoothing,
                             model.modal_load(forces), jnp.asarray(dt, model.omega.dtype), substeps, q0, v0,
                             solver, adjoint)
    y = model.displacement(q)
    n = modal_rhs_fn(model.omega, model.zeta, model.gamma, laws, values, augmented.phi_rows(), smoothing,
                     dt / substeps)
    om, ze = model.omega, model.zeta
    qdd = jax.vmap(lambda q_, v_, z_, p_: n(q_, v_, z_, p_)[0] - 2.0 * ze * om * v_ - om**2 * q_)(
        q, v, z, model.modal_load(forces))
    a = qdd @ model.phi.T
    finite = bool(jnp.all(jnp.isfinite(y)))
    if throw and not finite:
        raise FloatingPointError(
            f"augmented simulation diverged (non-finite response) with {augmented.describe()}; "
            f"try more substeps or a wider smoothing"
        )
    t = jnp.arange(forces.shape[0]) * dt
    return AugmentedResponse(t, y, q, v, finite, a, z)


@eqx.filter_jit
def _integrate_jit(omega, zeta, model, laws, values, rows, smoothing, loads, dt, substeps, q0, v0, solver, adjoint):
    # return_z=True: the (q, v, z) branch of integrate_augmented's result
    return cast(tuple[Array, Array, Array | None],
                integrate_augmented(omega, zeta, model.gamma, laws, values, rows, smoothing, loads, dt,
                                    substeps, q0, v0, return_z=True, solver=solver, adjoint=adjoint))


def integrate_switched(omega, zeta, gamma_fn, law_names, law_index, values, row, eps, loads, dt_save,
                       substeps: int = 1, restart=None, q_start=None, v_start=None):
    """One extra force whose law is chosen by a traced index into ``law_names``.

    ``values`` is padded to the longest parameter vector.  One compiled
    function then serves every law, DOF and starting point of a diagnosis
    (vmap over ``law_index``, ``values``, ``row``, ``eps``).  ``restart`` (T,)
    bool marks samples where a new recording starts from rest, so several
    recordings run in one scan; ``q_start``/``v_start`` (T, l), if given, are
    the modal states to start from there instead of rest (segments cut from
    the middle of a recording, sample 0 included).  The one-term case of
    :func:`integrate_terms`; returns q (T, l).
    """
    q, _, _ = integrate_terms(omega, zeta, gamma_fn, law_names, jnp.asarray(law_index)[None],
                              jnp.asarray(values)[None], jnp.asarray(row)[None], jnp.asarray(eps)[None], loads,
                              dt_save, substeps, restart, q_start, v_start)
    return q


class SwitchedForces(eqx.Module):
    """K extra forces with traced laws: force(q, v, z) -> modal force (l,), rate(z, v) -> z' (K,), ``minv``.

    Built by :meth:`build` from ``law_index`` (K,) traced indices into ``law_names``, ``values``
    (K, P), ``rows`` (K, l) mode-shape rows at the terms' DOFs, ``eps`` (K,) surrogate widths and
    ``dt`` the integration step (friction's stability floor, see ``rom._extra_forces``).  Added
    masses give the constant mass matrix I + sum_k m_k phi_k^T phi_k, inverted once (``minv``; no
    iteration in the time loop).  z (K,) are the terms' internal states: the Bouc-Wen variable of a
    ``bouc_wen`` term (rate v - beta |v| z - gamma v |z|), identically 0 for the others.
    """

    weights: Float[Array, "k 8"]
    gap: Float[Array, " k"]
    hysteresis: Float[Array, "k 3"]
    rows: Float[Array, "k l"]
    eps_v: Float[Array, " k"]
    eps_y: Float[Array, " k"]
    exact_y: Array
    minv: Float[Array, "l l"]

    @classmethod
    def build(cls, law_names, law_index, values, rows, eps, dt):
        w, gap, m_add, hyst = jax.vmap(lambda i, v: _law_weights(law_names, i, v))(law_index, values)
        rr = jnp.sum(rows**2, axis=1)
        eps_v = jnp.maximum(eps, jnp.abs(w[:, 4]) * rr * dt)
        eps_v = jnp.where(eps_v > 0, eps_v, 1.0)
        eps_y = jnp.where(eps > 0, eps, 1.0)
        n_modes = rows.shape[1]
        minv = jnp.linalg.inv(jnp.eye(n_modes, dtype=rows.dtype) + (rows.T * m_add) @ rows)
        return cls(w, gap, hyst, rows, eps_v, eps_y, eps <= 0, minv)

    def force(self, q, v, z):
        w, gap, eps_y = self.weights, self.gap, self.eps_y
        y = _rows_dot(self.rows, q)
        vv = _rows_dot(self.rows, v)
        bil = jnp.where(self.exact_y, jnp.maximum(jnp.abs(y) - gap, 0.0) * jnp.sign(y),
                        eps_y * jnp.logaddexp((jnp.abs(y) - gap) / eps_y, 0.0) * jnp.tanh(y / eps_y))
        f = -(w[:, 0] * y + w[:, 1] * vv + w[:, 2] * y**2 + w[:, 3] * y**3 + w[:, 4] * jnp.tanh(vv / self.eps_v)
              + w[:, 5] * jnp.abs(vv) * vv + w[:, 6] * bil + w[:, 7] * z)
        return _rows_t_dot(self.rows, f)

    def rate(self, z, v):
        h = self.hysteresis
        vv = _rows_dot(self.rows, v)
        return h[:, 0] * (vv - h[:, 1] * jnp.abs(vv) * z - h[:, 2] * vv * jnp.abs(z))

    def acceleration(self, omega, zeta, gamma_fn, q, v, z, p):
        """q'' = M^-1 (p - 2 zeta omega q' - omega^2 q - gamma(q) + extra forces)."""
        return _rows_dot(self.minv, p - 2.0 * zeta * omega * v - omega**2 * q - gamma_fn(q) + self.force(q, v, z))


class SwitchedTerm(itg.AbstractStateTerm):
    """The ROM's modal equation with the K extra forces of a :class:`SwitchedForces`."""

    omega: Float[Array, " l"]
    zeta: Float[Array, " l"]
    gamma_fn: Callable
    forces: SwitchedForces

    @property
    def n_internal(self) -> int:
        return self.forces.rows.shape[0]

    def rhs(self, t, q, v, z, p, args):
        lin = -2.0 * self.zeta * self.omega * v - self.omega**2 * q
        forces = self.forces
        return _rows_dot(forces.minv, lin + p - self.gamma_fn(q) + forces.force(q, v, z)) - lin, forces.rate(z, v)


# rows @ x and rows.T @ f written as products and sums: for the few modes and terms of a ROM, XLA fuses them
# with the elementwise work around them, where a dot is a library call of its own in every stage of every
# time step (under vmap and forward-mode tangents a batched matrix product each); the switched fits' time
# loop ran 1.8x faster so (4 lanes x 8 tangents, 2 modes, 3 terms: 81 -> 46 us per step).
def _rows_dot(rows, x):
    """rows (k, l) @ x (l, *batch) -> (k, *batch)."""
    return jnp.sum(rows.reshape(rows.shape + (1,) * (x.ndim - 1)) * x[None], axis=1)


def _rows_t_dot(rows, f):
    """rows (k, l).T @ f (k, *batch) -> (l, *batch)."""
    return jnp.sum(rows.reshape(rows.shape + (1,) * (f.ndim - 1)) * f[:, None], axis=0)


def integrate_terms(omega, zeta, gamma_fn, law_names, law_index, values, rows, eps, loads, dt_save,
                    substeps: int = 1, restart=None, q_start=None, v_start=None):
    """K extra forces with traced laws (see :func:`integrate_switched`); returns (q, v, z): (T, l), (T, l), (T, K).

    z are the terms' internal states (Bouc-Wen); they start at 0 at every record start and
    segment start (``restart``, the engine's restarts).
    """
    dtype = omega.dtype
    forces = SwitchedForces.build(law_names, law_index, values, rows, eps, dt_save / substeps)
    q_start = None if q_start is None else jnp.asarray(q_start, dtype)
    v_start = None if v_start is None else jnp.asarray(v_start, dtype)
    sol = itg.integrate(
        SwitchedTerm(omega, zeta, gamma_fn, forces), itg.ETDRK4(), loads=loads, dt_save=dt_save, substeps=substeps,
        q0=None if q_start is None else q_start[0], v0=None if v_start is None else v_start[0],
        restarts=None if restart is None else jnp.asarray(restart, bool), restart_q=q_start, restart_v=v_start,
        throw=False)
    return sol.q, sol.v, sol.z


def terms_acceleration(omega, zeta, gamma_fn, law_names, law_index, values, rows, eps, q, v, loads, dt, z=None):
    """Modal accelerations (T, l) from the equation of motion at the states (q, v, z) and loads (T, l).

    q'' = M^-1 (phi^T f - 2 zeta omega q' - omega^2 q - gamma(q) + extra forces): what an
    accelerometer sees (phi q''), without differentiating a simulated or measured signal.
    ``z`` (T, K): the terms' internal states from :func:`integrate_terms` (0 if None).
    """
    forces = SwitchedForces.build(law_names, law_index, values, rows, eps, dt)
    z = jnp.zeros((q.shape[0], law_index.shape[0]), q.dtype) if z is None else z
    return jax.vmap(lambda q_, v_, z_, p_: forces.acceleration(omega, zeta, gamma_fn, q_, v_, z_, p_))(q, v, z, loads)


_FEATURE_OF = {"linear_stiffness": 0, "viscous_damping": 1, "quadratic_stiffness": 2, "cubic_stiffness": 3,
               "coulomb_friction": 4, "quadratic_damping": 5, "bilinear_stiffness": 6}
N_FEATURES = 8  # the seven above and the Bouc-Wen state z


def _law_weights(law_names, law_index, values):
    """Feature weights (8,), clearance gap, added mass and state rate (on, beta, gamma) of ``law_names[law_index]``."""
    rows_w, gaps, masses, hyst = [], [], [], []
    for name in law_names:
        spec = rom.get_law(name)
        w = jnp.zeros(N_FEATURES, values.dtype)
        gap = jnp.zeros((), values.dtype)
        mass = jnp.zeros((), values.dtype)
        h = jnp.zeros(3, values.dtype)
        if name == "bilinear_stiffness":
            w = w.at[6].set(values[1])
            gap = values[0]
        elif name == "mass_change":
            mass = values[0]
        elif name == "bouc_wen":  # -(alpha k y + (1 - alpha) k z)
            k, alpha = values[0], values[1]
            w = w.at[0].set(alpha * k).at[7].set((1.0 - alpha) * k)
            h = jnp.stack([jnp.ones((), values.dtype), values[2], values[3]])
        elif name in _FEATURE_OF:
            w = w.at[_FEATURE_OF[name]].set(values[0])
        elif name != "none":
            raise ValueError(f"law {spec.name!r} has no feature form")
        rows_w.append(w)
        gaps.append(gap)
        masses.append(mass)
        hyst.append(h)
    return (jnp.stack(rows_w)[law_index], jnp.stack(gaps)[law_index], jnp.stack(masses)[law_index],
            jnp.stack(hyst)[law_index])
