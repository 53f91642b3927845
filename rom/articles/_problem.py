"""Calibration problems of the virtual articles: residuals of FE predictions vs the published tables.

Pure JAX functions of a parameter vector theta (logs of the positive section
parameters), so ``identification.calibrate_article`` can run gradient-based
least squares on them (forward-mode Jacobians through the eigen-solution and
the implicitly differentiated Newton static solution).
"""

from __future__ import annotations

from typing import Callable

import equinox as eqx
import jax.numpy as jnp
import numpy as np

from ._beam import natural_modes, solve_static


class CalibrationProblem(eqx.Module):
    """Weighted residuals r(theta): (f_FE / f_pub - 1) / freq_tol and (d_FE - d_pub) / static_tol_mm.

    ``build(params) -> BeamModel``; params = {name: exp(theta_i)}; the static
    test applies ``static_pattern`` (n_free,) scaled by each published load and
    reads ``static_dof`` (index into u; sign -1 reports a downward deflection).
    """

    name: str = eqx.field(static=True)
    parameter_names: tuple[str, ...] = eqx.field(static=True)
    build: Callable = eqx.field(static=True)
    theta0: jnp.ndarray
    target_frequencies_hz: jnp.ndarray
    static_loads_n: jnp.ndarray
    target_static_mm: jnp.ndarray
    static_pattern: jnp.ndarray
    static_dof: int = eqx.field(static=True)
    static_sign: float = eqx.field(static=True, default=1.0)
    freq_tol: float = eqx.field(static=True, default=0.01)
    static_tol_mm: float = eqx.field(static=True, default=0.3)
    prior_weight: float = eqx.field(static=True, default=0.0)
    # Small-load slope of the static curve (mm/N) the article must reproduce (0 = not imposed), to within
    # ``compliance_tol`` (relative).  Needed when the section's hardening law cannot follow the table's
    # shape: a plain least-squares fit of the whole curve then trades the initial slope against the
    # large-load points (see rom.articles._wing: the wing came out 3 % too soft at small loads).
    initial_compliance_mm_per_n: float = eqx.field(static=True, default=0.0)
    compliance_tol: float = eqx.field(static=True, default=0.001)
    compliance_load_n: float = eqx.field(static=True, default=1.0)

    def params(self, theta) -> dict:
        return {k: jnp.exp(theta[i]) for i, k in enumerate(self.parameter_names)}

    def predict(self, theta):
        """(frequencies Hz of the first len(targets) modes, static curve mm at the published loads, converged)."""
        freq, static, conv, _ = self._predict(theta)
        return freq, static, conv

    def _predict(self, theta):
        """predict() plus the small-load compliance (mm/N, from a load of ``compliance_load_n``)."""
        model = self.build(self.params(theta))
        n = self.target_frequencies_hz.shape[0]
        omega, _ = natural_modes(model, n)
        scale = jnp.concatenate([jnp.array([self.compliance_load_n]), self.static_loads_n])
        sol = solve_static(model, scale[:, None] * self.static_pattern[None, :], substeps=1)
        tip = 1e3 * self.static_sign * sol.u[:, self.static_dof]
        return omega / (2 * jnp.pi), tip[1:], sol.converged[1:], tip[0] / self.compliance_load_n

    def small_load_compliance(self, theta) -> float:
        """Slope (mm/N) of the article's static curve at zero load (from ``compliance_load_n``)."""
        return float(self._predict(theta)[3])

    def residuals(self, theta):
        return self.evaluate(theta)[0]

    def evaluate(self, theta):
        """(residuals, (frequencies Hz, static curve mm, converged, small-load compliance mm/N)) in one pass.

        One traced function for the residuals and everything reported about them, so a calibration
        compiles the FE model once (its Jacobian, with these as auxiliary outputs), not once per quantity.
        """
        prediction = self._predict(theta)
        freq, static, _, compliance = prediction
        r = [(freq / self.target_frequencies_hz - 1.0) / self.freq_tol,
             (static - self.target_static_mm) / self.static_tol_mm]
        if self.initial_compliance_mm_per_n:
            r.append(jnp.atleast_1d((compliance / self.initial_compliance_mm_per_n - 1.0) / self.compliance_tol))
        if self.prior_weight:
            r.append(self.prior_weight * (theta - self.theta0))
        return jnp.concatenate(r), prediction


def rms(a, b) -> float:
    return float(np.sqrt(np.mean((np.asarray(a) - np.asarray(b)) ** 2)))
