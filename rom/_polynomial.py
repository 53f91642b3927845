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
from functools import lru_cache, partial
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

SUM_UNROLL_MAX = 64
"""Per-case contractions over at most this many terms are written out as chains of multiply-adds of
slices: one fused elementwise loop over the cases (a reduce over a sliced-out monomial axis was
slower).  Plain reduces over a leading modal axis stay reduces: as chains of slice adds they made
the drop step about 1.5x and the integrator's per-case step about 2x slower."""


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


@lru_cache(maxsize=None)
def _factor_selectors(l: int, degree: int) -> np.ndarray:
    """selector[c, n, i] = 1 where factor c of monomial n is q_i."""
    idx = monomial_indices(l, degree)
    sel = np.zeros((degree, idx.shape[0], l))
    for c in range(degree):
        sel[c, np.arange(idx.shape[0]), idx[:, c]] = 1.0
    return sel


def monomial_jacobian(q, degree: int):
    """d monomials / d q, shape (n, l): product rule over the factors (no scatter)."""
    l = q.shape[-1]
    idx = monomial_indices(l, degree)
    sel = _factor_selectors(l, degree)
    jac = jnp.zeros((idx.shape[0], l), q.dtype)
    for c in range(degree):
        others = jnp.ones(idx.shape[0], q.dtype)
        for c2 in range(degree):
            if c2 != c:
                others = others * _rows(q, idx[:, c2])
        jac = jac + jnp.asarray(sel[c], q.dtype) * others[:, None]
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


DENSE_MAX_MODES = 8

# ---- mode-first forms: q has shape (l, *batch), coefficients (m, n) or (m, n, *batch).
# These serve single cases (batch = ()) and batch-native runs (batch axes last,
# so every operation is contiguous over the cases) with the same code.


def _contract(coef, x, core: int, n_contract: int = 1):
    """Sum the leading n_contract axes of x against the last core axes of coef.

    coef has ``core`` axes, plus the cases' batch axes when it differs per case.
    Shared coefficients make a matrix product; per-case ones an elementwise
    product and a sum, which stays contiguous over the trailing case axis
    (a batched dot with a trailing batch axis would be transposed every step).
    """
    if coef.ndim == core:  # shared coefficients
        return jnp.tensordot(coef, x, axes=n_contract)
    lead = core - n_contract
    contracted = coef.shape[lead:core]
    if int(np.prod(contracted)) > SUM_UNROLL_MAX:
        n_extra = x.ndim - n_contract - (coef.ndim - core)  # structural axes of x between its core and cases
        coef = coef.reshape(coef.shape[:core] + (1,) * n_extra + coef.shape[core:])
        expanded = x.reshape((1,) * lead + x.shape)
        return jnp.sum(coef * expanded, axis=tuple(range(lead, core)))
    flat = coef.reshape(coef.shape[:lead] + (-1,) + coef.shape[core:])
    return _contract_terms(flat, [x[idx] for idx in np.ndindex(*contracted)], lead + 1)


def _dot_modes(jac, q):
    """sum_i jac[r, i, ...] q[i, ...] without a batched dot (a reduce: measured faster than a chain of
    column multiply-adds, which lets XLA recompute jac's own chain inside every column's term)."""
    return jnp.sum(jac * q[None], axis=1)


def _rows(q, indices):
    """q[indices] along the leading axis as stacked slices, not a gather.

    Static slices transpose to pads (reverse mode stays elementwise), where a
    gather would transpose to a scatter-add, which is slow on a CPU.
    """
    return jnp.stack([q[int(i)] for i in indices])


def monomials_first(q, degree: int):
    """Monomials of degree ``degree`` along the leading (mode) axis: (n, *batch)."""
    idx = monomial_indices(q.shape[0], degree)
    out = _rows(q, idx[:, 0])
    for c in range(1, degree):
        out = out * _rows(q, idx[:, c])
    return out


def _products(q, degree: int) -> dict:
    """{index tuple: product} for every monomial of degree 1 .. ``degree`` of q (l, *batch)."""
    l = q.shape[0]
    out: dict[tuple[int, ...], Any] = {(i,): q[i] for i in range(l)}
    for d in range(2, degree + 1):
        for t in monomial_indices(l, d):
            t = tuple(int(i) for i in t)
            out[t] = out[t[:-1]] * out[(t[-1],)]
    return out


def monomial_terms(q, degree: int) -> list:
    """The monomials of :func:`monomials_first` as a list of (*batch) arrays (no stacking).

    Per-case coefficients are contracted against this list (:func:`_contract_terms`): a
    chain of multiply-adds that XLA fuses into one loop, where stacking first
    materialises the monomials every step.
    """
    prods = _products(q, degree)
    return [prods[tuple(int(i) for i in t)] for t in monomial_indices(q.shape[0], degree)]


def gamma_and_jacobian_terms(a, b, q):
    """(gamma(q), d gamma/dq) for q (m, *batch) straight from a, b (either may be per case).

    Each monomial contributes its coefficient column times its value to gamma and times
    its partial derivatives (at most ``degree`` distinct ones) to the Jacobian's columns:
    about the work of the dense tensors of :func:`jacobian_tensors`, reading only a and b.
    """
    m = q.shape[0]
    prods = _products(q, 3 if b is not None else 2)
    gam = jnp.zeros_like(q)
    cols = [jnp.zeros_like(q) for _ in range(m)]
    for degree, coef in ((2, a), (3, b)):
        if coef is None:
            continue
        if coef.ndim == 2:  # shared by all cases: broadcast over q's batch axes
            coef = coef.reshape(coef.shape + (1,) * (q.ndim - 1))
        for n, t in enumerate(monomial_indices(m, degree)):
            t = tuple(int(i) for i in t)
            c = coef[:, n]
            gam = gam + c * prods[t]
            for i in sorted(set(t)):
                rest = list(t)
                rest.remove(i)
                partial = prods[tuple(rest)] if len(rest) > 0 else 1.0
                cols[i] = cols[i] + (t.count(i) * c) * partial
    return gam, jnp.stack(cols, axis=1)


def _contract_terms(coef, terms, core: int):
    """sum_n coef[..., n, *batch] terms[n] over the last core axis of per-case coefficients.

    A chain of multiply-adds of slices: one elementwise loop (see SUM_UNROLL_MAX).  Its
    derivative rule is written by hand: autodiff of the chain would transpose each
    coefficient slice into a zero-padded copy of the whole coefficient array and add
    them up, n times the work of the one stacked product the cotangent needs (that sum
    was the largest cost of a per-case gradient run).
    """
    return _contract_terms_jvp(core, coef, tuple(terms))


def _is_zero(t) -> bool:
    return isinstance(t, jax.custom_derivatives.SymbolicZero)


def _coef_column(coef, n: int, term, core: int):
    """coef[..., n, *batch] shaped to broadcast against ``term`` (which may carry structural axes)."""
    lead = core - 1
    n_extra = jnp.ndim(term) - (coef.ndim - core)
    c = coef[(slice(None),) * lead + (n,)]
    return c.reshape(c.shape[:lead] + (1,) * n_extra + c.shape[lead:])


def _chain(core, coef, terms):
    """sum_n coef[..., n] terms[n], skipping symbolic-zero terms (a tangent's); None if all are."""
    out = None
    for n, term in enumerate(terms):
        if _is_zero(term):
            continue
        part = _coef_column(coef, n, term, core) * term
        out = part if out is None else out + part
    return out


@partial(jax.custom_jvp, nondiff_argnums=(0,))
def _contract_terms_jvp(core, coef, terms):
    return _chain(core, coef, terms)


@partial(_contract_terms_jvp.defjvp, symbolic_zeros=True)
def _contract_terms_rule(core, primals, tangents):
    coef, terms = primals
    d_coef, d_terms = tangents
    out = _chain(core, coef, terms)
    if out is None:  # primal terms are never symbolic zeros: only an empty list of terms gets here
        raise ValueError("_contract_terms needs at least one term")
    d_out = _chain(core, coef, d_terms)
    d_out = jnp.zeros_like(out) if d_out is None else d_out
    if _is_zero(d_coef):
        return out, d_out
    # d_coef against the stacked terms: a product and a reduce, which transposes to one
    # broadcast product (the cotangent of every coefficient at once).
    lead = core - 1
    n_extra = jnp.ndim(terms[0]) - (coef.ndim - core)
    shape = jnp.broadcast_shapes(*(jnp.shape(t) for t in terms))
    stacked = jnp.stack([jnp.broadcast_to(t, shape) for t in terms])  # (n, *extra, *batch)
    d_coef = d_coef.reshape(d_coef.shape[:core] + (1,) * n_extra + d_coef.shape[core:])
    return out, d_out + jnp.sum(d_coef * stacked.reshape((1,) * lead + stacked.shape), axis=lead)


def _contract_monomials(coef, q, degree: int, core: int):
    if coef.ndim == core or len(monomial_indices(q.shape[0], degree)) > SUM_UNROLL_MAX:
        return _contract(coef, monomials_first(q, degree), core)
    return _contract_terms(coef, monomial_terms(q, degree), core)


def gamma_first(a, b, q):
    """gamma(q) for q (m, *batch)."""
    out = jnp.zeros_like(q)
    if a is not None:
        out = out + _contract_monomials(a, q, 2, 2)
    if b is not None:
        out = out + _contract_monomials(b, q, 3, 2)
    return out


def monomial_jacobian_first(q, degree: int):
    """d monomials / d q for q (l, *batch): shape (n, l, *batch)."""
    l = q.shape[0]
    idx = monomial_indices(l, degree)
    sel = _factor_selectors(l, degree)
    extra = (1,) * (q.ndim - 1)
    jac = 0.0
    for c in range(degree):
        others = jnp.ones((idx.shape[0],) + q.shape[1:], q.dtype)
        for c2 in range(degree):
            if c2 != c:
                others = others * _rows(q, idx[:, c2])
        jac = jac + jnp.asarray(sel[c], q.dtype).reshape(sel[c].shape + extra) * others[:, None]
    return jac


def gamma_jacobian_first(a, b, q):
    """d gamma/dq for q (m, *batch): shape (m, m, *batch)."""
    m = q.shape[0]
    jac = jnp.zeros((m, m) + q.shape[1:], q.dtype)
    if a is not None:
        jac = jac + _contract(a, monomial_jacobian_first(q, 2), 2)
    if b is not None:
        jac = jac + _contract(b, monomial_jacobian_first(q, 3), 2)
    return jac


@lru_cache(maxsize=None)
def _placement(l: int, degree: int) -> np.ndarray:
    """One-hot map from monomial n to its index tuple: shape (n_monomials,) + (l,) * degree."""
    idx = monomial_indices(l, degree)
    out = np.zeros((idx.shape[0],) + (l,) * degree)
    for n, tup in enumerate(idx):
        out[(n,) + tuple(tup)] = 1.0
    return out


PLACEMENT_MAX_MODES = DENSE_MAX_MODES
"""Up to this many modes the dense tensors are built by a contraction with the one-hot placement of
every monomial (:func:`_placement`, n_monomials * l^degree entries: 6.4e7 floats at l = 20); above it
by writing each coefficient into its slot (the same numbers, memory l^(degree+1) only)."""

SHARED_DENSE_MAX_MODES = 64
"""With coefficients shared by all cases (no per-case axis), :class:`rom.ROMTerm` evaluates the force
and Jacobian from the dense tensors up to this many nonlinear modes: one matrix product with the
m(m+1)/2 quadratic monomials, m^4/2 multiply-adds per case, where the monomial form's Jacobian takes
m^2 * m(m+1)(m+2)/6 (about m/3 times more, and a worse loop).  The folded cubic tensor holds
m^2 * m(m+1)/2 floats (68 MB at m = 64).  Per-case coefficients keep the monomial form above
``DENSE_MAX_MODES``: there the tensors would be 3x the coefficients' memory for every case."""


def use_dense_tensors(m: int, per_case: bool) -> bool:
    """Whether the force and Jacobian of m nonlinear modes are evaluated from the dense tensors."""
    return m <= DENSE_MAX_MODES or (not per_case and m <= SHARED_DENSE_MAX_MODES)


def _symmetric_from_coefficients(coef, l: int, degree: int):
    """T[r, j, k(, m), ...] = coef[r, n] at the sorted index tuple of monomial n, zero elsewhere (not yet symmetrised)."""
    if l <= PLACEMENT_MAX_MODES:
        spec = "rn...,njk->rjk..." if degree == 2 else "rn...,njkm->rjkm..."
        return jnp.einsum(spec, coef, jnp.asarray(_placement(l, degree), coef.dtype))
    idx = monomial_indices(l, degree)
    out = jnp.zeros((coef.shape[0],) + (l,) * degree + coef.shape[2:], coef.dtype)
    # every monomial has its own sorted slot: a plain write, no accumulation
    return out.at[(slice(None),) + tuple(idx[:, c] for c in range(degree))].set(coef)


def jacobian_tensors(a, b, l: int):
    """Fully symmetric tensors with J_r(q) = JA_r q + JB_r : (q q^T).

    JA[r, i, k] = d^2 gamma_r / dq_i dq_k (the quadratic term's constant
    Hessian), JB[r, i, k, m] = d^3 gamma_r / dq_i dq_k dq_m / 2, each with the
    coefficients' batch axes last.  Then gamma(q) = J_quad(q) q / 2 +
    J_cub(q) q / 3 (Euler's theorem for homogeneous polynomials), so one
    contraction yields both the force and its Jacobian.
    """
    ja = jb = None
    if a is not None:
        t = _symmetric_from_coefficients(a, l, 2)
        ja = t + jnp.swapaxes(t, 1, 2)
    if b is not None:
        nb = b.ndim - 2
        t = _symmetric_from_coefficients(b, l, 3)
        tail = tuple(range(4, 4 + nb))
        perms = [(0, 1, 2, 3), (0, 1, 3, 2), (0, 2, 1, 3), (0, 2, 3, 1), (0, 3, 1, 2), (0, 3, 2, 1)]
        jb = sum(jnp.transpose(t, p + tail) for p in perms) / 2.0
    return ja, jb


def pair_reduced_cubic(jb):
    """Fold JB's symmetric last pair of axes onto the unique products q_k q_m (k <= m).

    JB (m, m, m, m, *batch) -> (m, m, m(m+1)/2, *batch) so the cubic Jacobian is
    one contraction with the m(m+1)/2 distinct quadratic monomials instead of
    all m^2 products (about half the work, and half the data per case).
    """
    m = jb.shape[0]
    pairs = monomial_indices(m, 2)
    weight = np.where(pairs[:, 0] == pairs[:, 1], 1.0, 2.0)
    folded = jb[:, :, pairs[:, 0], pairs[:, 1]]
    return folded * jnp.asarray(weight, jb.dtype).reshape((1, 1, -1) + (1,) * (jb.ndim - 4))


def _dense_parts(ja, jb_pairs, q):
    """(J_quad(q), J_cub(q)), each (m, m, *batch) or None: the two homogeneous Jacobians."""
    jq = None if ja is None else _contract(ja, q, 3)
    jc = None if jb_pairs is None else _contract_monomials(jb_pairs, q, 2, 3)
    return jq, jc


def jacobian_dense(ja, jb_pairs, q):
    """d gamma/dq for q (m, *batch) from the dense tensors (see :func:`gamma_and_jacobian_dense`)."""
    jq, jc = _dense_parts(ja, jb_pairs, q)
    parts = [x for x in (jq, jc) if x is not None]
    return sum(parts[1:], parts[0]) if parts else jnp.zeros((q.shape[0],) + q.shape, q.dtype)


def gamma_and_jacobian_dense(ja, jb_pairs, q):
    """(gamma(q), d gamma/dq) for q (m, *batch).

    ``ja`` from :func:`jacobian_tensors`, ``jb_pairs`` its cubic tensor folded by
    :func:`pair_reduced_cubic`.  Euler's theorem gives the force from the two
    homogeneous Jacobians: gamma = (J_quad / 2 + J_cub / 3) q.
    """
    m = q.shape[0]
    jq, jc = _dense_parts(ja, jb_pairs, q)
    jac = jnp.zeros((m, m) + q.shape[1:], q.dtype)
    weighted = jnp.zeros((m, m) + q.shape[1:], q.dtype)
    if jq is not None:
        jac = jac + jq
        weighted = weighted + 0.5 * jq
    if jc is not None:
        jac = jac + jc
        weighted = weighted + jc / 3.0
    return _dot_modes(weighted, q), jac
