"""Calibration of virtual-article section properties by gradient-based least squares.

Levenberg-Marquardt on a ``rom.articles.CalibrationProblem`` (weighted
residuals of FE frequencies and nonlinear static curve against the published
tables).  Jacobians are exact: forward mode through the eigen-solution and the
implicitly differentiated Newton equilibrium.

``method="lm"`` (default) jit-compiles one function returning (J, r) and runs
the damped Gauss-Newton iteration on the host (Nielsen's damping update): one
compilation of the FE model's Jacobian, which keeps the reproduce stage short.
``method="optimistix"`` runs ``optimistix.LevenbergMarquardt`` (the whole loop
compiled; same answer, much longer compile for these FE residuals).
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
    solver: str = ""  # which least-squares solver ran (the method's name and where it lives)


def levenberg_marquardt(fn_jac, theta0, max_steps=30, rtol=1e-8, atol=1e-10, damping0=1e-3):
    """Minimise 0.5 |r|^2 with (J, r) = fn_jac(theta): returns (theta, steps, converged)."""
    theta = np.asarray(theta0, float)
    jac, r = (np.asarray(a) for a in fn_jac(theta))
    cost = 0.5 * r @ r
    mu, nu = damping0 * np.max(np.diag(jac.T @ jac)), 2.0
    for step in range(1, max_steps + 1):
        g = jac.T @ r
        if np.max(np.abs(g)) < atol:
            return theta, step - 1, True
        a = jac.T @ jac
        delta = np.linalg.solve(a + mu * np.diag(np.maximum(np.diag(a), 1e-12)), -g)
        trial = theta + delta
        jac_t, r_t = (np.asarray(x) for x in fn_jac(trial))
        cost_t = 0.5 * r_t @ r_t
        predicted = -(g @ delta + 0.5 * delta @ a @ delta)
        rho = (cost - cost_t) / max(predicted, 1e-300) if np.isfinite(cost_t) else -1.0
        if rho > 0:
            done = abs(cost - cost_t) <= rtol * max(cost, 1e-300) or np.max(np.abs(delta)) < rtol
            theta, jac, r, cost = trial, jac_t, r_t, cost_t
            mu *= max(1 / 3, 1 - (2 * rho - 1) ** 3)
            nu = 2.0
            if done:
                return theta, step, True
        else:
            mu *= nu
            nu *= 2.0
    return theta, max_steps, False


def _with_aux(residuals, prediction):
    return residuals, (residuals, prediction)


def calibrate_article(problem, theta0=None, max_steps: int = 30, rtol: float = 1e-8, atol: float = 1e-10,
                      method: str = "lm") -> CalibrationResult:
    """Least-squares calibration; ``theta0`` defaults to ``problem.theta0``. Never raises on non-convergence."""
    if method not in ("lm", "optimistix"):
        raise ValueError(f"method must be 'lm' or 'optimistix', got {method!r}")
    theta0 = jnp.asarray(problem.theta0 if theta0 is None else theta0, float)
    if theta0.shape != (len(problem.parameter_names),):
        raise ValueError(f"theta0 must have shape ({len(problem.parameter_names)},) "
                         f"(log of {problem.parameter_names}), got {theta0.shape}")
    if not bool(jnp.all(jnp.isfinite(theta0))):
        raise ValueError("theta0 contains NaN or inf")
    evaluated = {}  # theta bytes -> (residuals, prediction): each theta is evaluated once
    if method == "optimistix":
        fn = lambda theta, args: problem.residuals(theta)  # noqa: E731
        solver = optx.LevenbergMarquardt(rtol=rtol, atol=atol)
        sol = optx.least_squares(fn, solver, theta0, max_steps=max_steps, throw=False)
        theta, steps, ok = sol.value, int(sol.stats["num_steps"]), bool(sol.result == optx.RESULTS.successful)
        message = "converged" if ok else f"optimistix: {sol.result}"
        solver = "optimistix.LevenbergMarquardt (method='optimistix')"
        compute = eqx.filter_jit(problem.evaluate)
    else:
        # One compiled function: the Jacobian with the residuals and the prediction as auxiliary outputs
        # (jitting residuals and predict for the report as well compiled the FE model twice more: two
        # thirds of the calibration's time).  Without LLVM's expensive passes its compile takes half as
        # long (~20 s -> ~10 s) for +0.1 s per evaluation (a few dozen at most); same results here.
        jac_and_values = jax.jit(jax.jacfwd(lambda th: _with_aux(*problem.evaluate(th)), has_aux=True),
                               compiler_options={"xla_llvm_disable_expensive_passes": True})

        def fn_jac(th):
            th = np.asarray(th, float)
            jac, out = jac_and_values(jnp.asarray(th))
            evaluated[th.tobytes()] = out
            return jac, out[0]

        theta, steps, ok = levenberg_marquardt(fn_jac, theta0, max_steps, rtol, atol)
        theta = jnp.asarray(theta)
        message = "converged" if ok else f"maximum of {max_steps} Levenberg-Marquardt steps reached"
        solver = ("in-house Levenberg-Marquardt with Nielsen damping (identification._calibration."
                  "levenberg_marquardt, method='lm')")
        compute = lambda th: jac_and_values(th)[1]  # noqa: E731

    def evaluated_at(th):
        key = np.asarray(th, float).tobytes()
        if key not in evaluated:
            evaluated[key] = compute(jnp.asarray(th, float))
        return evaluated[key]

    r0 = np.asarray(evaluated_at(theta0)[0])
    r, (freq, static, conv, _) = evaluated_at(theta)
    r, freq, static = np.asarray(r), np.asarray(freq), np.asarray(static)
    target_f = np.asarray(problem.target_frequencies_hz)
    return CalibrationResult(
        params={k: float(np.exp(theta[i])) for i, k in enumerate(problem.parameter_names)},
        theta=np.asarray(theta), success=ok, steps=steps,
        cost_initial=float(0.5 * r0 @ r0), cost=float(0.5 * r @ r),
        frequencies_hz=freq, static_mm=static,
        frequency_error_pct=100 * (freq / target_f - 1),
        static_rms_mm=float(np.sqrt(np.mean((static - np.asarray(problem.target_static_mm)) ** 2))),
        static_converged=bool(np.all(np.asarray(conv))),
        message=message, solver=solver)
