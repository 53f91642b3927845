from __future__ import annotations

import equinox as eqx
from jaxtyping import Array, Bool, Float, Int

from ._results import RESULTS


class Solution(eqx.Module):
    """Modal response at the save times, with the solver's per-interval diagnostics.

    ``newton_iterations``/``converged``/``residual`` are per save interval (the
    worst substep inside it); ``result`` is the first failure, if any, and
    ``first_failure`` the save index where it happened (-1 if none).  ``z`` holds the
    internal states of an :class:`integrators.AbstractStateTerm` at the save times, (T, m, *cases)
    (None for a modal term).  Cases trail (``*batch``) as the batch-native run returns them; a
    ``jax.vmap`` of :func:`integrators.integrate` puts them first on every field instead.
    """

    ts: Float[Array, " T"]
    q: Float[Array, "T l *batch"]
    v: Float[Array, "T l *batch"]
    newton_iterations: Int[Array, " T *batch"]
    converged: Bool[Array, " T *batch"]
    residual: Float[Array, " T *batch"]
    result: RESULTS
    first_failure: Int[Array, " *batch"]
    z: Float[Array, "T m *batch"] | None = None
