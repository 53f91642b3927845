from __future__ import annotations

import abc
from typing import Any, ClassVar

import equinox as eqx
from jaxtyping import Array, Bool, Float, Int

from .._term import AbstractModalTerm


class StepStats(eqx.Module):
    """Per-step diagnostics of an implicit solve (zeros for explicit solvers)."""

    iterations: Int[Array, ""]
    converged: Bool[Array, ""]
    residual: Float[Array, ""]


class AbstractModalSolver(eqx.Module):
    """One step of a modal system whose linear part is propagated exactly.

    ``init`` builds the per-mode step coefficients once for a step size (they
    depend on omega, zeta and dt only); ``step`` advances (q, v) from t0 to
    t0 + dt under a load p that is linear between p0 and p1.
    """

    order: ClassVar[int]
    name: ClassVar[str]

    @abc.abstractmethod
    def init(self, term: AbstractModalTerm, dt) -> Any:
        """Per-mode coefficients for step size dt."""

    @abc.abstractmethod
    def step(self, term: AbstractModalTerm, coeffs, t0, dt, q0, v0, p0, p1, args):
        """Return (q1, v1, StepStats)."""
