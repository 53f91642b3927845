"""Candidate physics fitted as augmented models through the free-run simulation.

For one law, every candidate DOF and several starting points form one batch:
the output-error least-squares problem (residuals whitened by the per-channel
noise floor) is solved by ``optimistix.LevenbergMarquardt`` (forward-mode
Jacobian: few parameters, many residuals) under ``jax.vmap``, jitted once per
law.  Parameters are fitted in dimensionless form, physical = scale x
transform(theta), with scales from the DOF's static stiffness, modal mass and
response amplitude so one tolerance suits every structure; the transforms keep
physically signed quantities positive (friction force, gap, contact stiffness,
quadratic damping) and the added mass / stiffness above the values that would
make the mass matrix or the static stiffness singular.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx

import rom

from ._augmented import integrate_augmented

FITTED_LAWS = ("linear_stiffness", "viscous_damping", "quadratic_stiffness", "cubic_stiffness",
               "coulomb_friction", "quadratic_damping", "bilinear_stiffness", "mass_change")


def _sp(x):
    return jnp.logaddexp(x, 0.0)


def _sp_inv(p):
    return np.log(np.expm1(p))


def _logit(p):
    return np.log(p / (1 - p))


# law -> (transform theta -> dimensionless value, starting points in dimensionless values)
def _transform(law, theta):
    if law in ("linear_stiffness", "mass_change"):
        return jnp.expm1(theta)  # > -1: keeps k_eff + k > 0 and the mass matrix positive
    if law in ("viscous_damping", "quadratic_stiffness", "cubic_stiffness"):
        return theta
    if law in ("coulomb_friction", "quadratic_damping"):
        return _sp(theta)
    if law == "bilinear_stiffness":
        return jnp.stack([jax.nn.sigmoid(theta[0]), _sp(theta[1])])
    raise ValueError(law)


def _starts(law) -> np.ndarray:
    """Starting thetas, shape (R, p)."""
    if law in ("linear_stiffness", "mass_change"):
        vals = np.array([-0.3, -0.05, 0.05, 0.3, 1.0])
        return np.log1p(vals)[:, None]
    if law in ("viscous_damping",):
        return np.array([[-0.02], [0.002], [0.02], [0.1]])
    if law in ("quadratic_stiffness", "cubic_stiffness"):
        return np.array([[-0.5], [-0.05], [0.05], [0.5]])
    if law in ("coulomb_friction", "quadratic_damping"):
        return _sp_inv(np.array([0.003, 0.03, 0.3]))[:, None]
    if law == "bilinear_stiffness":
        return np.array([[_logit(g), _sp_inv(k)] for g in (0.2, 0.5, 0.8) for k in (0.3, 3.0)])
    raise ValueError(law)


@dataclass
class FitProblem:
    """Training and validation data in the form the fits need (see :func:`prepare`)."""

    model: rom.ModalROM
    dt: float
    loads_train: list
    y_train: list
    loads_val: list
    y_val: list
    out_idx: np.ndarray
    sigma: np.ndarray
    dof_scales: dict  # per DOF: k_eff, m_eff, c_eff, y_max, y_rms, v_max, v_rms
    refit_linear: bool = False
    substeps: int = 1

    @property
    def n_train(self) -> int:
        return int(sum(y.size for y in self.y_train))


def dof_scales(model, y_sim_list, v_sim_list):
    phi = np.asarray(model.phi)
    om = np.asarray(model.omega)
    ys = np.concatenate(y_sim_list)
    vs = np.concatenate(v_sim_list)
    out = {}
    for d, name in enumerate(model.dofs):
        k_eff = 1.0 / np.sum(phi[d] ** 2 / om**2)
        m_eff = 1.0 / np.sum(phi[d] ** 2)
        y = ys[:, d]
        v = vs[:, d]
        y_max = float(np.quantile(np.abs(y), 0.995)) or 1e-12
        v_max = float(np.quantile(np.abs(v), 0.995)) or 1e-12
        out[name] = dict(k_eff=k_eff, m_eff=m_eff, c_eff=float(np.sqrt(k_eff * m_eff)), y_max=y_max,
                         y_rms=float(np.std(y)) or 1e-12, v_max=v_max, v_rms=float(np.std(v)) or 1e-12)
    return out


def law_scale(law, s) -> np.ndarray:
    return np.asarray({
        "linear_stiffness": [s["k_eff"]],
        "viscous_damping": [s["c_eff"]],
        "quadratic_stiffness": [s["k_eff"] / s["y_max"]],
        "cubic_stiffness": [s["k_eff"] / s["y_max"] ** 2],
        "coulomb_friction": [s["k_eff"] * s["y_rms"]],
        "quadratic_damping": [s["c_eff"] / s["v_max"]],
        "bilinear_stiffness": [s["y_max"], s["k_eff"]],
        "mass_change": [s["m_eff"]],
    }[law], dtype=float)


def law_smoothing(law, s) -> float:
    """Surrogate width used while fitting (see rom._extra_forces for the limit)."""
    if law == "coulomb_friction":
        return 0.01 * s["v_rms"]
    if law == "bilinear_stiffness":
        return 0.01 * s["y_max"]
    return 0.0


def _simulate(model, dt, loads, law, values, row, eps, lin_theta, substeps):
    om, ze = model.omega, model.zeta
    if lin_theta is not None:
        l = om.shape[0]
        om = om * jnp.exp(lin_theta[:l])
        ze = ze * jnp.exp(lin_theta[l:])
    laws = () if law is None else (law,)
    vals = () if law is None else (values,)
    rows = jnp.zeros((0, om.shape[0])) if law is None else row[None]
    q, _ = integrate_augmented(om, ze, model.gamma, laws, vals, rows, () if law is None else (eps,),
                               loads, dt, substeps)
    return q @ model.phi.T


def _residual_fn(problem: FitProblem, law, loads_list, y_list):
    model, dt = problem.model, jnp.asarray(problem.dt)
    out_idx = jnp.asarray(problem.out_idx)
    inv_sigma = jnp.asarray(1.0 / problem.sigma)
    n_lin = 2 * model.n_modes if problem.refit_linear else 0
    loads_list = [jnp.asarray(x) for x in loads_list]
    y_list = [jnp.asarray(x) for x in y_list]

    def residual(theta, args):
        row, scale, eps = args
        lin = theta[:n_lin] if n_lin else None
        th = theta[n_lin:]
        values = None if law is None else scale * _transform(law, th)
        parts = []
        for loads, y in zip(loads_list, y_list):
            ys = _simulate(model, dt, loads, law, values, row, eps, lin, problem.substeps)
            parts.append(((ys[:, out_idx] - y) * inv_sigma).ravel())
        r = jnp.concatenate(parts)
        return jnp.where(jnp.isfinite(r), r, 1e6)

    return residual


@dataclass
class CandidateFit:
    """One fitted candidate: a law at a DOF with physical parameters and its errors."""

    name: str
    dof: str | None
    parameters: dict
    n_parameters: int
    chi2_train: float  # whitened sum of squares on the training recordings
    nrmse_train: float
    nrmse_validation: float
    chi2_validation: float
    bic: float
    smoothing: float
    linear_theta: list | None
    converged: bool
    steps: int
    seconds: float = 0.0

    def extra_force(self) -> rom.ExtraForce:
        return rom.ExtraForce(self.name, self.dof, smoothing=self.smoothing, **self.parameters)

    def augmented(self, model) -> rom.AugmentedROM:
        if self.linear_theta is not None:
            th = np.asarray(self.linear_theta)
            l = model.n_modes
            model = rom.ModalROM(np.asarray(model.omega) * np.exp(th[:l]), np.asarray(model.zeta) * np.exp(th[l:]),
                                 model.phi, model.dofs, model.quadratic, model.cubic, model.meta)
        if self.name == "none":
            return rom.AugmentedROM(model)
        return rom.AugmentedROM(model, [self.extra_force()])


def _energy(y_list):
    return float(sum(np.sum(np.asarray(y) ** 2) for y in y_list))


def _metrics_fn(problem, law):
    """theta, args -> (chi2_train, sse_train, chi2_val, sse_val); sse in m^2."""
    sig = jnp.asarray(problem.sigma)
    fn_t = _residual_fn(problem, law, problem.loads_train, problem.y_train)
    fn_v = _residual_fn(problem, law, problem.loads_val, problem.y_val) if problem.y_val else None

    def metrics(theta, args):
        rt = fn_t(theta, args).reshape(-1, sig.shape[0])
        out = [jnp.sum(rt**2), jnp.sum((rt * sig) ** 2)]
        if fn_v is None:
            out += [jnp.nan, jnp.nan]
        else:
            rv = fn_v(theta, args).reshape(-1, sig.shape[0])
            out += [jnp.sum(rv**2), jnp.sum((rv * sig) ** 2)]
        return jnp.stack(out)

    return metrics


def fit_none(problem: FitProblem) -> CandidateFit:
    """The baseline itself (optionally with the linear part refitted) as the candidate ``none``."""
    t0 = time.perf_counter()
    n_lin = 2 * problem.model.n_modes if problem.refit_linear else 0
    l = problem.model.n_modes
    dummy = (jnp.zeros(l), jnp.zeros(0), jnp.zeros(()))
    fn = _residual_fn(problem, None, problem.loads_train, problem.y_train)
    metrics = _metrics_fn(problem, None)
    solver = optx.LevenbergMarquardt(rtol=1e-6, atol=1e-8)

    def run(th):
        if n_lin:
            sol = optx.least_squares(fn, solver, th, args=dummy, max_steps=60, throw=False)
            val, ok, steps = sol.value, sol.result == optx.RESULTS.successful, sol.stats["num_steps"]
        else:
            val, ok, steps = th, jnp.array(True), jnp.array(0)
        return val, metrics(val, dummy), ok, steps

    val, m, ok, steps = jax.jit(run)(jnp.zeros(n_lin))
    return _finish(problem, None, "none", None, np.asarray(val), dummy, n_lin, 0.0, np.asarray(m),
                   bool(ok), int(steps), t0)


def _finish(problem, law, name, dof, theta, args, n_lin, eps, m, converged, steps, t0):
    chi2_t, sse_t, chi2_v, sse_v = (float(x) for x in m)
    nv = float(np.sqrt(sse_v / _energy(problem.y_val))) if problem.y_val else float("nan")
    n = problem.n_train
    p = int(np.size(theta))
    bic = n * np.log(max(chi2_t, 1e-300) / n) + p * np.log(n)
    params = {}
    if law is not None:
        row, scale, _ = args
        values = np.asarray(scale) * np.asarray(_transform(law, jnp.asarray(theta[n_lin:])))
        params = {k: float(v) for k, v in zip(rom.get_law(law).parameters, np.atleast_1d(values))}
    return CandidateFit(
        name=name, dof=dof, parameters=params, n_parameters=p - n_lin if law else 0,
        chi2_train=chi2_t, nrmse_train=float(np.sqrt(sse_t / _energy(problem.y_train))),
        nrmse_validation=nv, chi2_validation=chi2_v, bic=float(bic), smoothing=float(eps),
        linear_theta=(np.asarray(theta[:n_lin]).tolist() if n_lin else None), converged=converged, steps=steps,
        seconds=time.perf_counter() - t0,
    )


def fit_law(problem: FitProblem, law: str, dofs=None, max_steps: int = 60) -> list[CandidateFit]:
    """Fit ``law`` at each DOF in ``dofs`` (all model DOFs by default), several starts each.

    One jit per law; the DOFs x starts batch is a vmap of optimistix LM.
    Returns the best start per DOF.
    """
    t0 = time.perf_counter()
    model = problem.model
    dofs = list(model.dofs if dofs is None else dofs)
    starts = _starts(law)
    n_lin = 2 * model.n_modes if problem.refit_linear else 0
    thetas, rows, scales, epss, owners = [], [], [], [], []
    phi = np.asarray(model.phi)
    for d in dofs:
        s = problem.dof_scales[d]
        for th in starts:
            thetas.append(np.concatenate([np.zeros(n_lin), th]))
            rows.append(phi[model.dof_index(d)])
            scales.append(law_scale(law, s))
            epss.append(law_smoothing(law, s))
            owners.append(d)
    thetas, rows, scales, epss = (jnp.asarray(np.asarray(x, float)) for x in (thetas, rows, scales, epss))
    fn = _residual_fn(problem, law, problem.loads_train, problem.y_train)
    solver = optx.LevenbergMarquardt(rtol=1e-6, atol=1e-8)

    metrics = _metrics_fn(problem, law)

    def one(th, row, scale, eps):
        sol = optx.least_squares(fn, solver, th, args=(row, scale, eps), max_steps=max_steps, throw=False)
        m = metrics(sol.value, (row, scale, eps))
        return sol.value, m, sol.result == optx.RESULTS.successful, sol.stats["num_steps"]

    vals, m, ok, steps = jax.jit(jax.vmap(one))(thetas, rows, scales, epss)
    vals, m, ok, steps = (np.asarray(x) for x in (vals, m, ok, steps))
    out = []
    for d in dofs:
        idx = [i for i, o in enumerate(owners) if o == d]
        best = min(idx, key=lambda i: m[i, 0] if np.isfinite(m[i, 0]) else np.inf)
        args = (rows[best], scales[best], epss[best])
        out.append(_finish(problem, law, law, d, vals[best], args, n_lin, float(epss[best]), m[best],
                           bool(ok[best]), int(steps[best]), t0))
    return out
