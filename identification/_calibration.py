"""Calibration of virtual-article section properties by gradient-based least squares.

Levenberg-Marquardt on a ``rom.articles.CalibrationProblem`` (weighted
residuals of FE frequencies and nonlinear static curve against the published
tables).  Jacobians are exact: forward mode through the eigen-solution and the
implicitly differentiated Newton equilibrium.

``method="lm"`` (default) runs the package's Levenberg-Marquardt
(:func:`identification._least_squares.levenberg_marquardt`) with its host
loop (Nielsen's damping update) around one compiled evaluation of the FE
model's residuals and Jacobian, which keeps the reproduce stage short.
``method="optimistix"`` runs ``optimistix.LevenbergMarquardt`` (the whole loop
compiled; same answer, much longer compile for these FE residuals).
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import equinox as eqx
import jax.numpy as jnp
import numpy as np
import optimistix as optx

from ._least_squares import levenberg_marquardt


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

    def to_json(self) -> dict:
        """A JSON-able dict (arrays as lists); :meth:`from_json` gives the same result back, bit for bit."""
        out = {}
        for f in fields(self):
            v = getattr(self, f.name)
            out[f.name] = v.tolist() if isinstance(v, np.ndarray) else v
        return out

    @classmethod
    def from_json(cls, data: dict) -> "CalibrationResult":
        kw = {f.name: data[f.name] for f in fields(cls)}
        for name in ("theta", "frequencies_hz", "static_mm", "frequency_error_pct"):
            kw[name] = np.asarray(kw[name], float)
        return cls(**kw)


def _residuals_with_prediction(theta, problem):
    """The calibration's residual for the LM, with the prediction (frequencies, static curve, ...) as aux."""
    return problem.evaluate(theta)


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
    if method == "optimistix":
        fn = lambda theta, args: problem.residuals(theta)  # noqa: E731
        solver = optx.LevenbergMarquardt(rtol=rtol, atol=atol)
        sol = optx.least_squares(fn, solver, theta0, max_steps=max_steps, throw=False)
        theta, steps, ok = sol.value, int(sol.stats["num_steps"]), bool(sol.result == optx.RESULTS.successful)
        message = "converged" if ok else f"optimistix: {sol.result}"
        evaluate = eqx.filter_jit(problem.evaluate)
        r0 = np.asarray(evaluate(theta0)[0])
        cost_initial = float(0.5 * r0 @ r0)
        r, (freq, static, conv, _) = evaluate(theta)
        solver_name = "optimistix.LevenbergMarquardt (method='optimistix')"
    else:
        # The host-driven LM compiles one function: the Jacobian with the residuals and the prediction as
        # auxiliary outputs (jitting residuals and predict for the report as well compiled the FE model twice
        # more: two thirds of the calibration's time).  Without LLVM's expensive passes its compile takes half
        # as long (~20 s -> ~10 s) for +0.1 s per evaluation (a few dozen at most); same results here.
        fit = levenberg_marquardt(_residuals_with_prediction, theta0, problem, max_steps=max_steps, rtol=rtol,
                                  xtol=rtol, gtol=atol, patience=1, update="nielsen", relative_damping=True,
                                  has_aux=True, loop="host",
                                  compiler_options={"xla_llvm_disable_expensive_passes": True})
        theta, steps, ok = fit.theta, int(fit.steps), bool(fit.converged)
        message = "converged" if ok else f"maximum of {max_steps} Levenberg-Marquardt steps reached"
        cost_initial = float(0.5 * fit.initial_cost)
        r, (freq, static, conv, _) = fit.residuals, fit.aux
        solver_name = ("the package's Levenberg-Marquardt, host loop with Nielsen damping "
                       "(identification._least_squares.levenberg_marquardt, method='lm')")
    r, freq, static = np.asarray(r), np.asarray(freq), np.asarray(static)
    target_f = np.asarray(problem.target_frequencies_hz)
    return CalibrationResult(
        params={k: float(np.exp(theta[i])) for i, k in enumerate(problem.parameter_names)},
        theta=np.asarray(theta), success=ok, steps=steps,
        cost_initial=cost_initial, cost=float(0.5 * r @ r),
        frequencies_hz=freq, static_mm=static,
        frequency_error_pct=100 * (freq / target_f - 1),
        static_rms_mm=float(np.sqrt(np.mean((static - np.asarray(problem.target_static_mm)) ** 2))),
        static_converged=bool(np.all(np.asarray(conv))),
        message=message, solver=solver_name)
