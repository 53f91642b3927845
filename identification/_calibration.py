"""Calibration of virtual-article section properties by gradient-based least squares.

Runs optimistix Levenberg-Marquardt on a ``rom.articles.CalibrationProblem``
(weighted residuals of FE frequencies and nonlinear static curve against the
published tables).  Jacobians are exact (forward mode through the eigen-
solution and the implicitly differentiated Newton equilibrium).
"""

from __future__ import annotations

from dataclasses import dataclass

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx


@dataclass(frozen=True)
class CalibrationResult:
    params: dict  # name -> calibrated value
    theta: np.ndarray  # log-parameters
    success: bool
    steps: int
    cost_initial: float  # 0.5 |r|^2
    cost: float
    frequencies_hz: np.ndarray
    static_mm: np.ndarray
    frequency_error_pct: np.ndarray
    static_rms_mm: float
    static_converged: bool
    message: str


def calibrate_article(problem, theta0=None, max_steps: int = 60, rtol: float = 1e-8, atol: float = 1e-8,
                      ) -> CalibrationResult:
    """Least-squares calibration; ``theta0`` defaults to ``problem.theta0``. Never raises on non-convergence."""
    theta0 = jnp.asarray(problem.theta0 if theta0 is None else theta0, float)
    if theta0.shape != (len(problem.parameter_names),):
        raise ValueError(f"theta0 must have shape ({len(problem.parameter_names)},) "
                         f"(log of {problem.parameter_names}), got {theta0.shape}")
    if not bool(jnp.all(jnp.isfinite(theta0))):
        raise ValueError("theta0 contains NaN or inf")
    fn = lambda theta, args: problem.residuals(theta)  # noqa: E731
    solver = optx.LevenbergMarquardt(rtol=rtol, atol=atol)
    sol = optx.least_squares(fn, solver, theta0, max_steps=max_steps, throw=False)
    theta = sol.value
    r0 = problem.residuals(theta0)
    r = problem.residuals(theta)
    freq, static, conv = eqx.filter_jit(problem.predict)(theta)
    freq, static = np.asarray(freq), np.asarray(static)
    target_f = np.asarray(problem.target_frequencies_hz)
    ok = bool(sol.result == optx.RESULTS.successful)
    return CalibrationResult(
        params={k: float(np.exp(theta[i])) for i, k in enumerate(problem.parameter_names)},
        theta=np.asarray(theta), success=ok, steps=int(sol.stats["num_steps"]),
        cost_initial=float(0.5 * r0 @ r0), cost=float(0.5 * r @ r),
        frequencies_hz=freq, static_mm=static,
        frequency_error_pct=100 * (freq / target_f - 1),
        static_rms_mm=float(np.sqrt(np.mean((static - np.asarray(problem.target_static_mm)) ** 2))),
        static_converged=bool(np.all(np.asarray(conv))),
        message="converged" if ok else f"optimistix: {sol.result}")
