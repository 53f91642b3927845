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
    (None for a modal term).
    """

    ts: Float[Array, " T"]
    q: Float[Array, "T l"]
    v: Float[Array, "T l"]
    newton_iterations: Int[Array, " T"]
    converged: Bool[Array, " T"]
    residual: Float[Array, " T"]
    result: RESULTS
    first_failure: Int[Array, ""]
    z: Float[Array, "T m"] | None = None
