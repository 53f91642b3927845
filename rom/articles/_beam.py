"""Geometrically nonlinear 3-D beam finite elements (co-rotational, energy based).

Each node carries 6 DOFs: three translations and *total* rotation parameters c
(global components, Cayley / conformal Rodrigues c = 2 tan(theta/2) n, equal
to the rotation vector to second order; the nodal triad is ``R(c) @ T0``).  An element takes
its rigid rotation from the current chord and the mean of the nodal e2 axes
(Crisfield's co-rotational frame); what is left are small local deformations

    axial stretch  l - L,   twist  theta_x,j - theta_x,i,
    end rotations  theta_y, theta_z (bending in two planes, Hermite cubics),

measured with a rotation logarithm accurate to O(theta^5).  The element strain energy is the
linear Euler-Bernoulli energy of these local quantities, optionally with a
quartic curvature term 1/4 EI beta kappa^4 (a *calibrated nonlinear section
parameter*, used by the wing stand-in, see ``_wing.py``).  Internal forces and
tangent stiffness are ``jax.grad``/``jax.hessian`` of the element energy,
assembled by scatter-add, so everything is jit/vmap/grad-able.

Meshes are chains: element e joins node e and e+1; node 0 is clamped.  The
free DOF vector u therefore is ``full[6:]`` of the (n_nodes*6,) vector.

Inertia is the consistent *linear* mass matrix (Hermite bending, linear axial
and torsion, no rotary inertia of bending), constant in time: fine for the
moderate rotations of the articles' dynamics.
"""

from __future__ import annotations

from typing import NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Bool, Float, Int

import integrators


# --- rotations ---------------------------------------------------------------
def _skew(v):
    return jnp.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]], dtype=v.dtype)


def rotation_matrix(c: Float[Array, "3"]) -> Float[Array, "3 3"]:
    """Rotation for Cayley (conformal Rodrigues) parameters c = 2 tan(theta/2) n.

    R = I + 4 / (4 + c.c) (S + S^2 / 2), S = skew(c): rational, smooth at 0, no
    branches (small jit graphs for element Hessians), valid for |theta| < pi.
    c equals the rotation vector theta n to second order.
    """
    k = _skew(c)
    return jnp.eye(3, dtype=c.dtype) + (4.0 / (4.0 + c @ c)) * (k + 0.5 * (k @ k))


def rotation_log(r: Float[Array, "3 3"]) -> Float[Array, "3"]:
    """Rotation vector of a near-identity rotation (element-local rotations).

    Cayley parameters c = 2 vee(r - r^T) / (1 + tr r) = 2 tan(theta/2) n, then
    theta n = c (1 - c.c / 12) + O(theta^5): relative error < 1e-5 for theta < 0.2.
    """
    w = jnp.array([r[2, 1] - r[1, 2], r[0, 2] - r[2, 0], r[1, 0] - r[0, 1]])
    c = 2.0 * w / (1.0 + jnp.trace(r))
    return c * (1.0 - (c @ c) / 12.0)


def rotation_vector(c: Float[Array, "3"]) -> Float[Array, "3"]:
    """Exact rotation vector theta n from Cayley parameters c (for reporting)."""
    t = jnp.sqrt(c @ c)
    safe = jnp.where(t > 1e-12, t, 1.0)
    return jnp.where(t > 1e-12, 2.0 * jnp.arctan(0.5 * safe) / safe, 1.0 - (c @ c) / 12.0) * c


# --- sections and model ------------------------------------------------------
class Sections(eqx.Module):
    """Per-element section properties (all shape (E,), SI units).

    EA axial (N), EIy / EIz bending about the local y / z axes (N m^2), GJ
    torsion (N m^2), m mass per length (kg/m), Ip polar mass moment per length
    (kg m), beta_y / beta_z quartic curvature coefficients (m^2; 0 = linear
    material).
    """

    EA: Float[Array, " E"]
    EIy: Float[Array, " E"]
    EIz: Float[Array, " E"]
    GJ: Float[Array, " E"]
    m: Float[Array, " E"]
    Ip: Float[Array, " E"]
    beta_y: Float[Array, " E"]
    beta_z: Float[Array, " E"]


class BeamModel(eqx.Module):
    """A clamped chain of co-rotational beam elements (node 0 clamped).

    nodes (N, 3) reference positions; frames (E, 3, 3) reference element
    triads, rows = local e1 (axis), e2, e3; point_mass (N,) lumped masses (kg);
    point_inertia (N, 3) lumped rotary inertias about global x, y, z (kg m^2).
    """

    nodes: Float[Array, "N 3"]
    frames: Float[Array, "E 3 3"]
    sections: Sections
    point_mass: Float[Array, " N"]
    point_inertia: Float[Array, "N 3"]

    @property
    def n_nodes(self) -> int:
        return self.nodes.shape[0]

    @property
    def n_elements(self) -> int:
        return self.frames.shape[0]

    @property
    def n_free(self) -> int:
        return 6 * (self.n_nodes - 1)

    @property
    def lengths(self):
        return jnp.linalg.norm(self.nodes[1:] - self.nodes[:-1], axis=1)

    # -- helpers -----------------------------------------------------------
    def _element_vectors(self, u):
        full = jnp.concatenate([jnp.zeros(6, u.dtype), u]).reshape(self.n_nodes, 6)
        return jnp.concatenate([full[:-1], full[1:]], axis=1)  # (E, 12)

    def _assemble_vector(self, fe):
        full = jnp.zeros((self.n_nodes, 6), fe.dtype).at[:-1].add(fe[:, :6]).at[1:].add(fe[:, 6:])
        return full.reshape(-1)[6:]

    def _assemble_matrix(self, ke):
        n = 6 * self.n_nodes
        e = np.arange(self.n_elements)[:, None] * 6 + np.arange(12)[None, :]  # (E, 12) global dofs
        rows = np.broadcast_to(e[:, :, None], ke.shape)
        cols = np.broadcast_to(e[:, None, :], ke.shape)
        k = jnp.zeros((n, n), ke.dtype).at[rows, cols].add(ke)
        return k[6:, 6:]

    def _element_args(self):
        s = self.sections
        return (self.nodes[:-1], self.nodes[1:], self.frames,
                jnp.stack([s.EA, s.EIy, s.EIz, s.GJ, s.beta_y, s.beta_z], axis=1))

    # -- mechanics -----------------------------------------------------------
    def strain_energy(self, u: Float[Array, " n"]) -> Float[Array, ""]:
        ue = self._element_vectors(u)
        return jnp.sum(jax.vmap(element_energy)(ue, *self._element_args()))

    def internal_force(self, u: Float[Array, " n"]) -> Float[Array, " n"]:
        """Nonlinear internal force dU/du at the free DOFs (N, N m)."""
        ue = self._element_vectors(u)
        fe = jax.vmap(jax.grad(element_energy))(ue, *self._element_args())
        return self._assemble_vector(fe)

    def tangent_stiffness(self, u: Float[Array, " n"]) -> Float[Array, "n n"]:
        """d internal_force / du, assembled from element Hessians."""
        ue = self._element_vectors(u)
        ke = jax.vmap(jax.jacfwd(jax.jacfwd(element_energy)))(ue, *self._element_args())
        return self._assemble_matrix(ke)

    def force_and_stiffness(self, u: Float[Array, " n"]):
        """(internal_force(u), tangent_stiffness(u)) from one pass over the elements."""
        ue = self._element_vectors(u)
        grad = jax.grad(element_energy)
        ke, fe = jax.vmap(jax.jacfwd(lambda *a: (grad(*a), grad(*a)), has_aux=True))(ue, *self._element_args())
        return self._assemble_vector(fe), self._assemble_matrix(ke)

    def mass_matrix(self) -> Float[Array, "n n"]:
        s = self.sections
        me = jax.vmap(element_mass)(self.nodes[:-1], self.nodes[1:], self.frames, s.m, s.Ip)
        m = self._assemble_matrix(me)
        lumped = jnp.concatenate([jnp.repeat(self.point_mass[:, None], 3, axis=1), self.point_inertia], axis=1)
        return m + jnp.diag(lumped.reshape(-1)[6:])

    def rigid_translation(self, axis: int) -> Float[Array, " n"]:
        """Free-DOF influence vector of a unit rigid translation of the clamp along global axis."""
        r = jnp.zeros((self.n_nodes, 6)).at[:, axis].set(1.0)
        return r.reshape(-1)[6:]


def element_energy(ue, xi, xj, frame, props):
    """Strain energy of one co-rotational element (see module docstring)."""
    ea, eiy, eiz, gj, beta_y, beta_z = props
    length0 = jnp.linalg.norm(xj - xi)
    d = xj + ue[6:9] - xi - ue[0:3]
    length = jnp.sqrt(d @ d)
    e1 = d / length
    qi = rotation_matrix(ue[3:6])
    qj = rotation_matrix(ue[9:12])
    t0 = frame.T  # columns = reference local axes
    p = 0.5 * (qi @ t0[:, 1] + qj @ t0[:, 1])
    e3 = jnp.cross(e1, p)
    e3 = e3 / jnp.linalg.norm(e3)
    e2 = jnp.cross(e3, e1)
    rr = jnp.stack([e1, e2, e3], axis=1)
    ti = rotation_log(rr.T @ qi @ t0)
    tj = rotation_log(rr.T @ qj @ t0)
    stretch = length - length0
    energy = 0.5 * ea * stretch**2 / length0 + 0.5 * gj * (tj[0] - ti[0]) ** 2 / length0
    # bending: Hermite curvature kappa(xi) = ((6 xi - 4) a + (6 xi - 2) b) / L, 3-point Gauss (exact for kappa^4)
    gauss_x = jnp.array([0.5 - 0.5 * np.sqrt(0.6), 0.5, 0.5 + 0.5 * np.sqrt(0.6)])
    gauss_w = jnp.array([5.0, 8.0, 5.0]) / 18.0
    for ei, beta, a, b in ((eiz, beta_z, ti[2], tj[2]), (eiy, beta_y, ti[1], tj[1])):
        kappa = ((6 * gauss_x - 4) * a + (6 * gauss_x - 2) * b) / length0
        density = 0.5 * ei * kappa**2 + 0.25 * ei * beta * kappa**4
        energy = energy + length0 * jnp.sum(gauss_w * density)
    return energy


def element_mass(xi, xj, frame, m, ip):
    """Consistent 12x12 element mass in global axes (translations + twist inertia)."""
    length = jnp.linalg.norm(xj - xi)
    pts = np.array([0.0694318442029737, 0.3300094782075719, 0.6699905217924281, 0.9305681557970263])
    wts = np.array([0.1739274225337269, 0.3260725774662731, 0.3260725774662731, 0.1739274225337269])
    local = jnp.zeros((12, 12))
    for x, w in zip(pts, wts):
        h1, h2 = 1 - 3 * x**2 + 2 * x**3, length * (x - 2 * x**2 + x**3)
        h3, h4 = 3 * x**2 - 2 * x**3, length * (-(x**2) + x**3)
        nu = jnp.zeros(12).at[0].set(1 - x).at[6].set(x)
        nv = jnp.zeros(12).at[1].set(h1).at[5].set(h2).at[7].set(h3).at[11].set(h4)
        nw = jnp.zeros(12).at[2].set(h1).at[4].set(-h2).at[8].set(h3).at[10].set(-h4)
        nt = jnp.zeros(12).at[3].set(1 - x).at[9].set(x)
        local = local + w * length * (m * (jnp.outer(nu, nu) + jnp.outer(nv, nv) + jnp.outer(nw, nw))
                                      + ip * jnp.outer(nt, nt))
    t = jnp.kron(jnp.eye(4), frame)  # local = frame @ global per 3-block
    return t.T @ local @ t


def element_frame(xi, xj, up_hint) -> np.ndarray:
    """Reference triad (rows e1, e2, e3) of a straight element; e2 lies in the plane of e1 and ``up_hint``."""
    e1 = np.asarray(xj, float) - np.asarray(xi, float)
    e1 /= np.linalg.norm(e1)
    e3 = np.cross(e1, up_hint)
    if np.linalg.norm(e3) < 1e-9:
        raise ValueError("up_hint is parallel to an element axis; choose another section orientation")
    e3 /= np.linalg.norm(e3)
    e2 = np.cross(e3, e1)
    return np.stack([e1, e2, e3])


# --- solvers -------------------------------------------------------------------
class StaticSolution(NamedTuple):
    u: Float[Array, "S n"]
    converged: Bool[Array, " S"]
    iterations: Int[Array, " S"]
    residual: Float[Array, " S"]


def _internal_force_residual(u, model_and_load):
    model, f = model_and_load
    return model.internal_force(u) - f


def _residual_and_stiffness(u, model_and_load):
    model, f = model_and_load
    fint, k = model.force_and_stiffness(u)
    return fint - f, k


def _converged(f, res, rtol=1e-9):
    # the floor of the residual is set by round-off in the stiffest (axial) terms
    return res <= 1e3 * rtol * jnp.maximum(jnp.linalg.norm(f), 1e-6)


def _equilibrium(model, f, u0, max_iter=40, rtol=1e-9):
    """Newton on f_int(u) = f from u0 (integrators.newton_root: the tangent stiffness in closed form, the
    derivative by the implicit-function theorem, u0 none): (u, iterations, residual norm), all float."""
    sol = integrators.newton_root(_internal_force_residual, u0, (model, f),
                                  tol=rtol * jnp.maximum(jnp.linalg.norm(f), 1e-6), max_steps=max_iter,
                                  residual_and_jacobian=_residual_and_stiffness)
    return sol.value, sol.iterations.astype(u0.dtype), sol.residual


def solve_static(model: BeamModel, loads: Float[Array, "S n"], substeps: int = 1) -> StaticSolution:
    """Nonlinear static equilibria for a sequence of load vectors (load stepping).

    Each load step starts Newton from the previous solution; ``substeps``
    intermediate increments (linear in load) are inserted before each step.
    Differentiable (implicit function theorem, not unrolled Newton).
    """
    loads = jnp.asarray(loads)
    if loads.ndim != 2 or loads.shape[1] != model.n_free:
        raise ValueError(f"loads must have shape (n_steps, {model.n_free}), got {loads.shape}")
    prev = jnp.concatenate([jnp.zeros((1, model.n_free)), loads[:-1]])

    def step(u, fs):
        f_prev, f = fs

        def increment(carry, k):
            # the increments as a loop, not unrolled: one Newton in the compiled program whatever ``substeps``
            # (each copy of the FE Newton costs seconds of compilation); the last one is the step's load itself
            u, ok, its = carry
            fk = jnp.where(k == substeps, f, f_prev + (f - f_prev) * k / substeps)
            u, it, res = _equilibrium(model, fk, u)
            return (u, ok & _converged(fk, res), its + it), res

        (u, ok, its), res = jax.lax.scan(increment, (u, jnp.array(True), jnp.zeros(())),
                                         jnp.arange(1, substeps + 1))
        return u, (u, ok, its.astype(int), res[-1])

    _, (u, conv, its, res) = jax.lax.scan(step, jnp.zeros(model.n_free), (prev, loads))
    return StaticSolution(u, conv, its, res)


def natural_modes(model: BeamModel, n_modes: int):
    """First n_modes (omega rad/s, mass-normalised phi (n_free, n_modes)) at u = 0."""
    k = model.tangent_stiffness(jnp.zeros(model.n_free))
    m = model.mass_matrix()
    lc = jnp.linalg.cholesky(m)
    a = jax.scipy.linalg.solve_triangular(lc, jax.scipy.linalg.solve_triangular(lc, k, lower=True).T, lower=True)
    w2, v = jnp.linalg.eigh(0.5 * (a + a.T))
    phi = jax.scipy.linalg.solve_triangular(lc.T, v[:, :n_modes], lower=False)
    return jnp.sqrt(jnp.maximum(w2[:n_modes], 0.0)), phi


class DynamicSolution(NamedTuple):
    u: Float[Array, "T n"]
    v: Float[Array, "T n"]
    converged: Bool[Array, " T"]
    iterations: Int[Array, " T"]


def newmark(model: BeamModel, damping: Float[Array, "n n"], forces: Float[Array, "T n"], dt: float,
            max_iter: int = 25, rtol: float = 1e-9) -> DynamicSolution:
    """Implicit average-acceleration Newmark (unconditionally stable, 2nd order) with Newton.

    M a + C v + f_int(u) = f(t), from rest at u = 0; forces sampled every dt.
    """
    m = model.mass_matrix()
    beta, gamma = 0.25, 0.5
    n = model.n_free
    a0 = jnp.linalg.solve(m, forces[0] - model.internal_force(jnp.zeros(n)))

    def step(state, f):
        u, v, a = state
        u_pred = u + dt * v + dt**2 * (0.5 - beta) * a
        v_pred = v + dt * (1 - gamma) * a

        scale = jnp.maximum(jnp.linalg.norm(f) + jnp.linalg.norm(m @ a), 1e-9)

        def cond(s):
            _, it, res = s
            return (it < max_iter) & (res > rtol * scale)

        def body(s):
            un, it, _ = s
            fint, k = model.force_and_stiffness(un)
            an = (un - u_pred) / (beta * dt**2)
            r = m @ an + damping @ (v_pred + gamma * dt * an) + fint - f
            kt = k + damping * (gamma / (beta * dt)) + m / (beta * dt**2)
            return un - jnp.linalg.solve(kt, r), it + 1, jnp.linalg.norm(r)

        un, it, res = jax.lax.while_loop(cond, body, (u_pred, 0, jnp.array(jnp.inf)))
        an = (un - u_pred) / (beta * dt**2)
        vn = v_pred + gamma * dt * an
        return (un, vn, an), (un, vn, res <= rtol * scale * 1e3, it)

    z = jnp.zeros(n)
    _, (u, v, conv, its) = jax.lax.scan(step, (z, z, a0), forces[1:])
    return DynamicSolution(jnp.concatenate([z[None], u]), jnp.concatenate([z[None], v]),
                           jnp.concatenate([jnp.array([True]), conv]), jnp.concatenate([jnp.array([0]), its]))
