"""N-dimensional multilinear interpolation on a rectilinear grid (jit / vmap / grad-safe).

The published aero look-up tables of seed 001 are "multi-dimensional look-up
tables ... computed with a multi-linear interpolation" (section 4.1.2); this is
that interpolation.  Outside the grid there is no silent extrapolation: every
axis has an explicit edge policy,

* ``"clamp"``: the query is held at the nearest edge value (the table's last
  column is used; the derivative along that axis is zero out there);
* ``"error"``: a query outside ``[axis[0], axis[-1]]`` raises -- a ``ValueError``
  for concrete (non-traced) inputs, an ``eqx.error_if`` runtime error under jit;
* ``"extrapolate"``: linear extrapolation of the first / last grid interval (chosen
  explicitly; the caller reports when it happens, e.g. the flight summary's
  ``envelope`` counts the steps beyond the dynamic-pressure axis).

Whichever policy is chosen, a caller that clamps or extrapolates must say so in
its results (the flight loads flag strips outside the angle-of-attack range and
the mission summary the steps beyond the dynamic-pressure range).

Exact on the grid points (the weight of the lower node is exactly 1 there) and
linear along every axis between them.
"""

from __future__ import annotations

from typing import Sequence

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax.core import Tracer
from jaxtyping import Array, Float

EDGE_POLICIES = ("clamp", "error", "extrapolate")


def _is_concrete(x) -> bool:
    return not isinstance(x, Tracer)


class Table(eqx.Module):
    """Values on a rectilinear grid: ``values[i1, ..., id, *channels]`` at ``axes[k][ik]``.

    Attributes:
        axes: one strictly increasing 1-D array per dimension (at least 2 points).
        values: shape ``(len(axes[0]), ..., len(axes[d-1]), *channels)``.
        names: a name per axis (used in error messages), e.g. ``("q_psf", "alpha_deg")``.
        edge: one policy for all axes or one per axis (``"clamp"`` / ``"error"`` / ``"extrapolate"``).
    """

    axes: tuple
    values: Float[Array, "..."]
    names: tuple[str, ...] = eqx.field(static=True)
    edge: tuple[str, ...] = eqx.field(static=True)
    ranges: tuple = eqx.field(static=True)

    def __init__(self, axes: Sequence, values, names: Sequence[str] | None = None, edge="clamp"):
        axes = tuple(jnp.asarray(a, jnp.result_type(float)) for a in axes)
        self.axes = axes
        self.values = jnp.asarray(values, jnp.result_type(float))
        self.names = tuple(names) if names is not None else tuple(f"x{k}" for k in range(len(axes)))
        self.edge = (edge,) * len(axes) if isinstance(edge, str) else tuple(edge)
        self.ranges = tuple(
            (float(a[0]), float(a[-1])) if _is_concrete(a) else (float("nan"), float("nan")) for a in axes
        )

    def __check_init__(self):
        d = len(self.axes)
        if d == 0:
            raise ValueError("a Table needs at least one axis")
        if len(self.names) != d or len(self.edge) != d:
            raise ValueError(f"names and edge must give one entry per axis ({d}), got {self.names}, {self.edge}")
        for pol in self.edge:
            if pol not in EDGE_POLICIES:
                raise ValueError(f"edge policy must be one of {EDGE_POLICIES}, got {pol!r}")
        if self.values.ndim < d:
            raise ValueError(f"values must have at least {d} dimensions (one per axis), got {self.values.shape}")
        for k, a in enumerate(self.axes):
            if a.ndim != 1 or a.shape[0] < 2:
                raise ValueError(f"axis {self.names[k]!r} must be 1-D with at least 2 points, got shape {a.shape}")
            if self.values.shape[k] != a.shape[0]:
                raise ValueError(
                    f"values dimension {k} has {self.values.shape[k]} entries but axis {self.names[k]!r} "
                    f"has {a.shape[0]} points"
                )
            if _is_concrete(a) and not bool(np.all(np.diff(np.asarray(a, float)) > 0)):
                raise ValueError(f"axis {self.names[k]!r} must be strictly increasing")

    @property
    def ndim(self) -> int:
        return len(self.axes)

    def with_edge(self, edge) -> "Table":
        """The same table under another edge policy."""
        return Table(self.axes, self.values, self.names, edge)

    def __call__(self, *coords):
        return interpolate(self, *coords)


def _check_range(table: Table, k: int, x):
    lo, hi = table.axes[k][0], table.axes[k][-1]
    bad = (x < lo) | (x > hi) | ~jnp.isfinite(x)
    msg = f"{table.names[k]} outside the table range [{table.ranges[k][0]:g}, {table.ranges[k][1]:g}] (edge policy 'error')"
    if _is_concrete(x) and _is_concrete(lo):
        if bool(np.any(np.asarray(bad))):
            raise ValueError(f"{msg}: got {np.asarray(x)}")
        return x
    return eqx.error_if(x, bad, msg)


def interpolate(table: Table, *coords) -> Float[Array, "..."]:
    """Multilinear value at one point (one scalar coordinate per axis).

    Returns an array of the channel shape ``values.shape[d:]``.  Use ``jax.vmap``
    for many points; gradients flow through the coordinates and the values.
    """
    d = table.ndim
    if len(coords) != d:
        raise ValueError(f"interpolate needs {d} coordinates {table.names}, got {len(coords)}")
    out = table.values
    for k, x in enumerate(coords):
        axis = table.axes[k]
        x = jnp.asarray(x, axis.dtype)
        if x.ndim != 0:
            raise ValueError(f"coordinate {table.names[k]!r} must be a scalar (vmap for many points), got {x.shape}")
        if table.edge[k] == "error":
            x = _check_range(table, k, x)
        weights = extrapolation_weights(axis, x) if table.edge[k] == "extrapolate" else hat_weights(axis, x)
        out = jnp.tensordot(weights, out, axes=(0, 0))
    return out


def hat_weights(axis, x):
    """Weights of the piecewise-linear "hat" basis of ``axis`` at x (x clamped to the axis range).

    At most two neighbouring weights are non-zero and they sum to 1; on a grid
    point the weight of that point is exactly 1.  A dense contraction with
    these weights is the multilinear interpolation, with no gathers (cheap to
    compile, vmap- and grad-friendly).
    """
    x = jnp.clip(x, axis[0], axis[-1])
    left = jnp.concatenate([axis[:1] - 1.0, axis[:-1]])
    right = jnp.concatenate([axis[1:], axis[-1:] + 1.0])
    rising = (x - left) / (axis - left)
    falling = (right - x) / (right - axis)
    return jnp.clip(jnp.minimum(rising, falling), 0.0, 1.0)


def extrapolation_weights(axis, x):
    """Hat weights inside the axis range; outside it the linear weights of the first / last interval
    (1 - t, t with t < 0 or t > 1), so the interpolant continues as a straight line."""
    n = axis.shape[0]
    inside = hat_weights(axis, x)
    below, above = x < axis[0], x > axis[-1]
    lo = jnp.where(above, n - 2, 0)
    t = (x - axis[lo]) / (axis[lo + 1] - axis[lo])
    idx = jnp.arange(n)
    outside = (1.0 - t) * (idx == lo) + t * (idx == lo + 1)
    return jnp.where(below | above, outside, inside)


def interpolate_many(table: Table, points: Float[Array, "n d"]) -> Float[Array, "n ..."]:
    """:func:`interpolate` at many points (rows of ``points``)."""
    points = jnp.asarray(points)
    if points.ndim != 2 or points.shape[1] != table.ndim:
        raise ValueError(f"points must have shape (n, {table.ndim}) for axes {table.names}, got {points.shape}")
    if table.edge.count("error") and _is_concrete(points):
        for k in range(table.ndim):
            if table.edge[k] == "error":
                _check_range(table, k, points[:, k])
    return jax.vmap(lambda p: interpolate(table, *[p[k] for k in range(table.ndim)]))(points)
