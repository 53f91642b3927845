"""Free-run simulation of a ROM with extra forces that depend on y, v and a at a DOF.

``rom.simulate`` passes only q to the state-dependent force, so velocity- and
acceleration-dependent laws (damping, friction, added mass) need their own
stepper.  This is the Cox-Matthews ETDRK4 scheme of ``integrators.ETDRK4`` with
the stage *velocities* carried too (the integrators' version needs only the
stage displacements); the linear part of every mode is still propagated exactly
by ``integrators.transition_matrix`` / ``integrators.forcing_columns``.

Added mass (``mass_change``) is resolved in closed form at every stage:
(I + sum_e m_e phi_e^T phi_e) q'' = phi^T f - 2 zeta omega q' - omega^2 q - gamma(q) + sum_e phi_e^T f_e.

Everything is a pure function of arrays (jit/vmap/jacfwd-ready); the DOF of an
extra force enters only through its mode-shape row, so a batch of candidate
DOFs is a ``vmap`` over rows.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import Array, Float

import integrators as itg
import rom


def etdrk4_coefficients(omega, zeta, dt):
    """Per-mode ETDRK4 coefficients (as in ``integrators.ETDRK4.init``)."""
    full = itg.transition_matrix(omega, zeta, dt)
    half = itg.transition_matrix(omega, zeta, dt / 2)
    c_half = itg.forcing_columns(omega, zeta, dt / 2, 1)[..., 0]
    c = itg.forcing_columns(omega, zeta, dt, 3)
    phi1, phi2, phi3 = c[..., 0], c[..., 1], c[..., 2]
    return full, half, c_half, phi1 - 3.0 * phi2 + 4.0 * phi3, 2.0 * phi2 - 4.0 * phi3, 4.0 * phi3 - phi2


def modal_rhs_fn(omega, zeta, gamma_fn, laws, values, rows, smoothing, dt):
    """n(q, v, p) such that q'' = -2 zeta omega v - omega^2 q + n (load p included).

    ``laws``/``smoothing``: tuples of law names / widths (static); ``values``: tuple
    of parameter vectors; ``rows``: (E, l) mode-shape rows at the force DOFs.
    """
    specs = [rom.get_law(name) for name in laws]
    masses = [v[s.added_mass_index] if s.added_mass_index is not None else None for s, v in zip(specs, values)]
    has_mass = any(m is not None for m in masses)
    if has_mass:
        eye = jnp.eye(omega.shape[0], dtype=omega.dtype)
        mass = eye
        for m, r in zip(masses, rows):
            if m is not None:
                mass = mass + m * jnp.outer(r, r)

    def rhs(q, v, p):
        lin = -2.0 * zeta * omega * v - omega**2 * q
        total = p - gamma_fn(q)
        for spec, val, r, eps in zip(specs, values, rows, smoothing):
            if spec.name == "mass_change" or spec.name == "none":
                continue
            dt_mass = jnp.dot(r, r) * dt
            total = total + r * spec.force(val, jnp.dot(r, q), jnp.dot(r, v), eps, dt_mass)
        if has_mass:
            acc = jnp.linalg.solve(mass, lin + total)
            return acc - lin
        return total

    return rhs


def integrate_augmented(omega, zeta, gamma_fn, laws, values, rows, smoothing, loads, dt_save,
                        substeps: int = 1, q0=None, v0=None):
    """(q, v) at the save times under modal loads (T, l) linear between samples."""
    dtype = omega.dtype
    n_modes = omega.shape[0]
    q0 = jnp.zeros(n_modes, dtype) if q0 is None else jnp.asarray(q0, dtype)
    v0 = jnp.zeros(n_modes, dtype) if v0 is None else jnp.asarray(v0, dtype)
    dt = dt_save / substeps
    full, half, c_half, b1, b2, b4 = etdrk4_coefficients(omega, zeta, dt)
    n = modal_rhs_fn(omega, zeta, gamma_fn, laws, values, rows, smoothing, dt)

    def prop(mat, q, v):
        return mat[:, 0, 0] * q + mat[:, 0, 1] * v, mat[:, 1, 0] * q + mat[:, 1, 1] * v

    def step(q0_, v0_, p0, p1):
        pm = 0.5 * (p0 + p1)
        n_u = n(q0_, v0_, p0)
        hq, hv = prop(half, q0_, v0_)
        aq, av = hq + c_half[:, 0] * n_u, hv + c_half[:, 1] * n_u
        n_a = n(aq, av, pm)
        bq, bv = hq + c_half[:, 0] * n_a, hv + c_half[:, 1] * n_a
        n_b = n(bq, bv, pm)
        haq, hav = prop(half, aq, av)
        w = 2.0 * n_b - n_u
        cq, cv = haq + c_half[:, 0] * w, hav + c_half[:, 1] * w
        n_c = n(cq, cv, p1)
        fq, fv = prop(full, q0_, v0_)
        nab = n_a + n_b
        return (fq + b1[:, 0] * n_u + b2[:, 0] * nab + b4[:, 0] * n_c,
                fv + b1[:, 1] * n_u + b2[:, 1] * nab + b4[:, 1] * n_c)

    def interval(carry, xs):
        q, v = carry
        pa, pb = xs
        if substeps == 1:
            q, v = step(q, v, pa, pb)
        else:
            for i in range(substeps):
                q, v = step(q, v, pa + (i / substeps) * (pb - pa), pa + ((i + 1) / substeps) * (pb - pa))
        return (q, v), (q, v)

    _, (qs, vs) = jax.lax.scan(interval, (q0, v0), (loads[:-1], loads[1:]))
    return jnp.concatenate([q0[None], qs]), jnp.concatenate([v0[None], vs])


class AugmentedResponse(eqx.Module):
    """Physical and modal response of an augmented ROM at the sample times."""

    t: Float[Array, " T"]
    y: Float[Array, "T n"]
    q: Float[Array, "T l"]
    v: Float[Array, "T l"]
    finite: bool = eqx.field(static=True, default=True)


def simulate_augmented(augmented, forces, dt: float, *, substeps: int = 1, q0=None, v0=None,
                       throw: bool = True) -> AugmentedResponse:
    """Free-run an ``rom.AugmentedROM`` (or a plain ``rom.ModalROM``) from rest.

    ``forces`` (T, n_dof) N at ``model.dofs``, linear between samples of step dt.
    A non-finite response raises with ``throw=True`` (else ``finite`` is False).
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
    q, v = _integrate_jit(model.omega, model.zeta, model, laws, values, augmented.phi_rows(), smoothing,
                          model.modal_load(forces), jnp.asarray(dt, model.omega.dtype), substeps, q0, v0)
    y = model.displacement(q)
    finite = bool(jnp.all(jnp.isfinite(y)))
    if throw and not finite:
        raise FloatingPointError(
            f"augmented simulation diverged (non-finite response) with {augmented.describe()}; "
            f"try more substeps or a wider smoothing"
        )
    t = jnp.arange(forces.shape[0]) * dt
    return AugmentedResponse(t, y, q, v, finite)


@eqx.filter_jit
def _integrate_jit(omega, zeta, model, laws, values, rows, smoothing, loads, dt, substeps, q0, v0):
    return integrate_augmented(omega, zeta, model.gamma, laws, values, rows, smoothing, loads, dt,
                               substeps, q0, v0)


def integrate_switched(omega, zeta, gamma_fn, law_names, law_index, values, row, eps, loads, dt_save,
                       substeps: int = 1):
    """One extra force whose law is chosen by a traced index into ``law_names``.

    ``values`` is padded to the longest parameter vector; ``mass_change`` is the
    rank-one added mass m phi_e^T phi_e (Sherman-Morrison).  One compiled
    function then serves every law, DOF and starting point of a diagnosis
    (vmap over ``law_index``, ``values``, ``row``, ``eps``).
    """
    specs = [rom.get_law(n) for n in law_names]
    branches = [lambda p, y, v, e, dm, s=s: s.force(p, y, v, e, dm) for s in specs]
    mass_flags = jnp.asarray([s.added_mass_index is not None for s in specs])
    dtype = omega.dtype
    n_modes = omega.shape[0]
    dt = dt_save / substeps
    full, half, c_half, b1, b2, b4 = etdrk4_coefficients(omega, zeta, dt)
    m_add = jnp.where(mass_flags[law_index], values[0], 0.0)
    rr = jnp.dot(row, row)
    dt_mass = rr * dt

    def n(q, v, p):
        lin = -2.0 * zeta * omega * v - omega**2 * q
        f = jax.lax.switch(law_index, branches, values, jnp.dot(row, q), jnp.dot(row, v), eps, dt_mass)
        total = p - gamma_fn(q) + row * f
        rhs = lin + total
        acc = rhs - row * (m_add * jnp.dot(row, rhs) / (1.0 + m_add * rr))
        return acc - lin

    def prop(mat, q, v):
        return mat[:, 0, 0] * q + mat[:, 0, 1] * v, mat[:, 1, 0] * q + mat[:, 1, 1] * v

    def step(q0_, v0_, p0, p1):
        pm = 0.5 * (p0 + p1)
        n_u = n(q0_, v0_, p0)
        hq, hv = prop(half, q0_, v0_)
        aq, av = hq + c_half[:, 0] * n_u, hv + c_half[:, 1] * n_u
        n_a = n(aq, av, pm)
        bq, bv = hq + c_half[:, 0] * n_a, hv + c_half[:, 1] * n_a
        n_b = n(bq, bv, pm)
        haq, hav = prop(half, aq, av)
        w = 2.0 * n_b - n_u
        n_c = n(haq + c_half[:, 0] * w, hav + c_half[:, 1] * w, p1)
        fq, fv = prop(full, q0_, v0_)
        nab = n_a + n_b
        return (fq + b1[:, 0] * n_u + b2[:, 0] * nab + b4[:, 0] * n_c,
                fv + b1[:, 1] * n_u + b2[:, 1] * nab + b4[:, 1] * n_c)

    def interval(carry, xs):
        q, v = carry
        pa, pb = xs
        for i in range(substeps):
            q, v = step(q, v, pa + (i / substeps) * (pb - pa), pa + ((i + 1) / substeps) * (pb - pa))
        return (q, v), q

    z = jnp.zeros(n_modes, dtype)
    _, qs = jax.lax.scan(interval, (z, z), (loads[:-1], loads[1:]))
    return jnp.concatenate([z[None], qs])
