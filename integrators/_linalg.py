"""Small dense solves written as straight-line array code.

Under ``vmap`` over thousands of cases, ``jnp.linalg.solve`` on tiny (l <= 8)
systems becomes one LAPACK call per case; unrolled Gaussian elimination is plain
elementwise work that XLA vectorises across the batch.  The Newton matrices
I - Gamma1 J are close to the identity for any sensible step, so elimination
without pivoting is safe there; larger systems fall back to LAPACK.
"""

from __future__ import annotations

import jax.numpy as jnp

UNROLL_MAX = 8


def solve_small(a, b):
    """Solve a x = b for a (n, n, *batch), b (n, *batch); unrolled for n <= UNROLL_MAX."""
    n = a.shape[0]
    if n > UNROLL_MAX:
        am = jnp.moveaxis(jnp.moveaxis(a, 0, -1), 0, -1)  # (*batch, rows, cols)
        bm = jnp.moveaxis(b, 0, -1)[..., None]
        return jnp.moveaxis(jnp.linalg.solve(am, bm)[..., 0], -1, 0)
    rows = [a[i] for i in range(n)]
    rhs = [b[i] for i in range(n)]
    for k in range(n):
        inv = 1.0 / rows[k][k]
        for i in range(k + 1, n):
            f = rows[i][k] * inv
            rows[i] = rows[i] - f * rows[k]
            rhs[i] = rhs[i] - f * rhs[k]
    x = [None] * n
    for i in reversed(range(n)):
        acc = rhs[i]
        for j in range(i + 1, n):
            acc = acc - rows[i][j] * x[j]
        x[i] = acc / rows[i][i]
    return jnp.stack(x)



def materialize(x):
    """x, computed once: an identity product along the leading axis that XLA cannot fuse through.

    XLA duplicates a cheap elementwise producer into every consumer that fuses it; an
    unrolled solve slices its right-hand side and matrix row by row, so a force or
    Jacobian built from per-case coefficients (a long multiply-add chain) would be
    recomputed in each row operation -- measured 2-4x slower steps, depending on which
    outputs the caller keeps.  ``lax.optimization_barrier`` does not stop this on the
    CPU (it is removed before fusion); a product with the identity is an unfusible op
    costing n multiply-adds per element.
    """
    n = x.shape[0]
    return jnp.tensordot(jnp.eye(n, dtype=x.dtype), x, axes=1)

