"""Modal polynomial restoring forces (seed eqs. 15/22) and their potential form.

gamma_r(q) = sum_{j<=k} a^r_jk q_j q_k + sum_{j<=k<=m} b^r_jkm q_j q_k q_m

with the monomials in lexicographic order of (j, k) and (j, k, m).  The
*general* form (the papers') has l * l(l+1)/2 quadratic and l * l(l+1)(l+2)/6
cubic coefficients and may be non-conservative.  The *potential* form derives
gamma = grad U from a cubic + quartic potential
U(q) = sum_{j<=k<=m} c_jkm q_j q_k q_m + sum_{j<=k<=m<=n} d_jkmn q_j q_k q_m q_n,
so the restoring force can never inject energy.  Both map to the same (a, b).
"""

from __future__ import annotations

import itertools
from functools import lru_cache

import jax.numpy as jnp
import numpy as np


def n_quadratic(l: int) -> int:
    return l * (l + 1) // 2


def n_cubic(l: int) -> int:
    return l * (l + 1) * (l + 2) // 6


def n_quartic(l: int) -> int:
    return l * (l + 1) * (l + 2) * (l + 3) // 24


@lru_cache(maxsize=None)
def monomial_indices(l: int, degree: int) -> np.ndarray:
    """Index tuples j <= k (<= m ...) in lexicographic order, shape (n, degree)."""
    combos = list(itertools.combinations_with_replacement(range(l), degree))
    return np.array(combos, dtype=np.int32).reshape(len(combos), degree)


def monomials(q, degree: int):
    """All monomials of the given degree, shape (n,)."""
    idx = monomial_indices(q.shape[-1], degree)
    out = q[..., idx[:, 0]]
    for c in range(1, degree):
        out = out * q[..., idx[:, c]]
    return out


def monomial_jacobian(q, degree: int):
    """d monomials / d q, shape (n, l): product rule over the factors."""
    l = q.shape[-1]
    idx = monomial_indices(l, degree)
    jac = jnp.zeros((idx.shape[0], l), q.dtype)
    rows = np.arange(idx.shape[0])
    for c in range(degree):
        others = jnp.ones(idx.shape[0], q.dtype)
        for c2 in range(degree):
            if c2 != c:
                others = others * q[idx[:, c2]]
        jac = jac.at[rows, idx[:, c]].add(others)
    return jac


@lru_cache(maxsize=None)
def potential_to_force_map(l: int, degree: int) -> np.ndarray:
    """Linear map P with coef_force[r, n] = sum_p P[r, n, p] coef_potential[p].

    The potential monomial of degree ``degree`` with index tuple s contributes
    to gamma_r the monomial s minus one r (sorted), times the multiplicity of r
    in s.  Force monomials have degree ``degree - 1``.
    """
    pot = monomial_indices(l, degree)
    force = monomial_indices(l, degree - 1)
    lookup = {tuple(row): i for i, row in enumerate(force)}
    out = np.zeros((l, len(force), len(pot)))
    for p, s in enumerate(pot):
        s = list(s)
        for r in set(s):
            rest = list(s)
            rest.remove(r)
            out[r, lookup[tuple(rest)], p] += s.count(r)
    return out


def potential_coefficients_to_general(c, d, l: int):
    """(c: cubic potential, d: quartic potential) -> (a, b) of the general form."""
    a = None if c is None else jnp.einsum("rnp,p->rn", potential_to_force_map(l, 3), c)
    b = None if d is None else jnp.einsum("rnp,p->rn", potential_to_force_map(l, 4), d)
    return a, b


def polynomial_potential(q, c, d):
    """U(q) for the potential form."""
    u = jnp.zeros((), q.dtype)
    if c is not None:
        u = u + jnp.dot(c, monomials(q, 3))
    if d is not None:
        u = u + jnp.dot(d, monomials(q, 4))
    return u


def is_conservative(a, b, l: int, atol: float = 1e-9) -> bool:
    """True when (a, b) is the gradient of a polynomial potential (Jacobian symmetric)."""
    rng = np.random.default_rng(0)
    for _ in range(3):
        q = jnp.asarray(rng.standard_normal(l))
        jac = jnp.zeros((l, l))
        if a is not None:
            jac = jac + a @ monomial_jacobian(q, 2)
        if b is not None:
            jac = jac + b @ monomial_jacobian(q, 3)
        scale = 1.0 + float(jnp.max(jnp.abs(jac)))
        if float(jnp.max(jnp.abs(jac - jac.T))) > atol * scale:
            return False
    return True
