"""Candidate physics fitted as augmented models through the free-run simulation.

A fit is a set of K term slots (law chosen by a traced index, unused slots
``none``) plus the baseline's own parameters: frequencies and damping (log
ratios), input scale, input and output offsets and each training record's
initial modal state.  Every candidate DOF and several starting points form one
batch: the output-error least-squares problem (residuals whitened by the
per-channel noise floor, in the measured quantity: displacement, velocity or
acceleration from the equation of motion) is solved by Levenberg-Marquardt
(:func:`identification._least_squares.levenberg_marquardt`, forward-mode
Jacobian: few parameters, many residuals) under ``jax.vmap``.  Which entries of
the full parameter vector are free is data (an index vector), so one compiled
fit serves every law, DOF, start and round of a problem's shapes
(:class:`BatchFitter`).  Long records are screened on
segments cut from them (:func:`segment_problem`).  Parameters are fitted in dimensionless form, physical = scale x
transform(theta), with scales from the DOF's static stiffness, modal mass and
response amplitude so one tolerance suits every structure; the transforms keep
physically signed quantities positive (friction force, gap, contact stiffness,
quadratic damping) and the added mass / stiffness above the values that would
make the mass matrix or the static stiffness singular.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field

import jax
import jax.numpy as jnp
import numpy as np
from numpy.typing import DTypeLike

import rom

from ._augmented import integrate_augmented  # noqa: F401  (re-exported for older callers)
from ._least_squares import levenberg_marquardt

FITTED_LAWS = ("linear_stiffness", "viscous_damping", "quadratic_stiffness", "cubic_stiffness",
               "coulomb_friction", "quadratic_damping", "bilinear_stiffness", "mass_change", "bouc_wen")
# bouc_wen (hysteretic joint, rom._extra_forces): A = 1 and n = 1 fixed; fitted k (> 0), alpha in (0, 1),
# beta > 0 and gamma with |gamma| <= beta (stable, softening loops): 4 parameters in the information criterion.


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
    if law == "bouc_wen":  # k, alpha, beta, gamma = beta tanh(.)
        beta = _sp(theta[2])
        return jnp.stack([_sp(theta[0]), jax.nn.sigmoid(theta[1]), beta, beta * jnp.tanh(theta[3])])
    raise ValueError(law)


def _starts(law) -> np.ndarray:
    """Starting thetas, shape (R, p)."""
    if law in ("linear_stiffness", "mass_change"):
        vals = np.array([-0.3, -0.05, 0.05, 0.5])
        return np.log1p(vals)[:, None]
    if law in ("viscous_damping",):
        return np.array([[-0.02], [0.002], [0.02], [0.1]])
    if law in ("quadratic_stiffness", "cubic_stiffness"):
        return np.array([[-0.5], [-0.05], [0.05], [0.5]])
    if law in ("coulomb_friction", "quadratic_damping"):
        return _sp_inv(np.array([0.003, 0.03, 0.3]))[:, None]
    if law == "bilinear_stiffness":
        return np.array([[_logit(g), _sp_inv(k)] for g in (0.3, 0.7) for k in (0.5, 3.0)])
    if law == "bouc_wen":  # initial stiffness k, alpha, yield displacement z_u = 1 / (beta + gamma) (x y_max)
        return np.array([[_sp_inv(k), _logit(a), _sp_inv(1.0 / (1.5 * zu)), np.arctanh(0.5)]
                         for k in (0.3, 1.0) for a in (0.2, 0.6) for zu in (0.15, 0.5)])
    raise ValueError(law)


KINDS = ("y", "v", "a")  # measured quantities: displacement, velocity, acceleration


@dataclass
class FitProblem:
    """Training and validation data in the form the fits need.

    ``sel`` indexes each measured channel into [y (n_dof) | v (n_dof) | a (n_dof)];
    ``in_idx`` the input DOFs (their offsets are fitted); ``in_scale`` their force RMS;
    ``init_scale`` (2l,) the modal displacement / velocity amplitudes that scale the
    fitted initial states; ``start_train``: per training record (q0, v0) to start
    from (segments), None = from rest.
    """

    model: rom.ModalROM
    dt: float
    loads_train: list
    y_train: list
    loads_val: list
    y_val: list
    sel: np.ndarray
    sigma: np.ndarray
    dof_scales: dict  # per DOF: k_eff, m_eff, c_eff, y_max, y_rms, v_max, v_rms
    refit_linear: bool = False
    substeps: int = 1
    start_train: list | None = None
    in_idx: np.ndarray | None = None
    in_scale: np.ndarray | None = None
    init_scale: np.ndarray | None = None
    n_slots: int = 1

    @property
    def n_train(self) -> int:
        return int(sum(y.size for y in self.y_train))

    @property
    def n_train_samples(self) -> int:
        return int(sum(y.shape[0] for y in self.y_train))

    @property
    def n_out(self) -> int:
        return int(self.sel.size)

    @property
    def need_a(self) -> bool:
        return bool(np.any(self.sel >= 2 * self.model.n_dofs))

    def layout(self) -> "Layout":
        n_in = 0 if self.in_idx is None else int(self.in_idx.size)
        return Layout(self.n_slots, self.model.n_modes, n_in, self.n_out, len(self.y_train))

    def channel_weights(self, ys) -> np.ndarray:
        """Per-channel NRMSE weights: each quantity (y, v, a) normalised by its own energy, kinds averaged."""
        kinds = self.sel // self.model.n_dofs
        energy = np.array([sum(float(np.sum(np.asarray(y)[:, c] ** 2)) for y in ys) for c in range(self.n_out)])
        w = np.zeros(self.n_out)
        present = np.unique(kinds)
        for k in present:
            m = kinds == k
            w[m] = 1.0 / (present.size * max(energy[m].sum(), 1e-300))
        return w


@dataclass(frozen=True)
class Layout:
    """Blocks of the full parameter vector: K term slots x P_MAX, linear 2l, input scale, offsets, initial states."""

    K: int
    l: int
    n_in: int
    n_out: int
    R: int

    @property
    def terms(self):
        return slice(0, self.K * P_MAX)

    @property
    def lin(self):
        a = self.K * P_MAX
        return slice(a, a + 2 * self.l)

    @property
    def scale(self):
        return self.K * P_MAX + 2 * self.l

    @property
    def in_off(self):
        a = self.scale + 1
        return slice(a, a + self.n_in)

    @property
    def out_off(self):
        a = self.scale + 1 + self.n_in
        return slice(a, a + self.n_out)

    @property
    def init(self):
        a = self.out_off.stop
        return slice(a, a + 2 * self.l * self.R)

    @property
    def size(self):
        return self.init.stop + 1  # + one dummy entry (padding of free-index vectors)

    def free(self, slots, lin=False, scale=False, offsets=False, init=False) -> np.ndarray:
        idx = []
        for k in slots:
            idx += list(range(k * P_MAX, (k + 1) * P_MAX))

        def r(s):
            return list(range(s.start, s.stop))

        if lin:
            idx += r(self.lin)
        if scale:
            idx.append(self.scale)
        if offsets:
            idx += r(self.in_off) + r(self.out_off)
        if init:
            idx += r(self.init)
        return np.asarray(idx, dtype=np.int32)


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


_LAW_SCALES = {  # the natural size of each parameter, from the DOF's scales (only the law's own are read)
    "linear_stiffness": lambda s: [s["k_eff"]],
    "viscous_damping": lambda s: [s["c_eff"]],
    "quadratic_stiffness": lambda s: [s["k_eff"] / s["y_max"]],
    "cubic_stiffness": lambda s: [s["k_eff"] / s["y_max"] ** 2],
    "coulomb_friction": lambda s: [s["k_eff"] * s["y_rms"]],
    "quadratic_damping": lambda s: [s["c_eff"] / s["v_max"]],
    "bilinear_stiffness": lambda s: [s["y_max"], s["k_eff"]],
    "mass_change": lambda s: [s["m_eff"]],
    "bouc_wen": lambda s: [s["k_eff"], 1.0, 1.0 / s["y_max"], 1.0 / s["y_max"]],
}


def law_scale(law, s) -> np.ndarray:
    return np.asarray(_LAW_SCALES[law](s), dtype=float)


def law_smoothing(law, s) -> float:
    """Surrogate width used while fitting (see rom._extra_forces for the limit)."""
    if law == "coulomb_friction":
        return 0.01 * s["v_rms"]
    if law == "bilinear_stiffness":
        return 0.01 * s["y_max"]
    return 0.0


# parsimony: a law that reduces to a simpler one at its fitted parameters
# (law -> test(params, scales) -> (simpler law, its parameters) or None)
def reduced_law(law, params, s, gap_tol: float = 0.05):
    """The simpler law a fitted law reduces to (``(name, parameters)``), or None.

    bilinear_stiffness with its gap under ``gap_tol`` x the DOF's response amplitude
    is a linear stiffness k = k_contact (exact at gap = 0); one whose gap exceeds
    the largest response never touches: nothing.

    bouc_wen (A = n = 1) is a linear stiffness k when its hysteretic share is
    negligible (1 - alpha < ``gap_tol``: exact at alpha = 1) or when it never
    yields ((beta + gamma) y_max < ``gap_tol``: then z = y to that order, the force
    is -k y); with a yield displacement z_u = 1 / (beta + gamma) under ``gap_tol`` x
    y_max and a negligible elastic share (alpha k < ``gap_tol`` x the DOF's static
    stiffness) it is a Coulomb friction of force (1 - alpha) k z_u (exact as z_u -> 0).
    """
    if law == "bouc_wen":
        k, alpha = params["k"], params["alpha"]
        rate = params["beta"] + params["gamma"]
        if 1.0 - alpha < gap_tol or rate * s["y_max"] < gap_tol:
            return "linear_stiffness", {"k": k}
        if 1.0 < gap_tol * rate * s["y_max"] and alpha * k < gap_tol * s["k_eff"]:
            return "coulomb_friction", {"force": (1.0 - alpha) * k / rate}
        return None
    if law == "bilinear_stiffness":
        if params["gap"] < gap_tol * s["y_max"]:
            return "linear_stiffness", {"k": params["k_contact"]}
        if params["gap"] > 1.5 * s["y_max"]:
            return "none", {}
    return None


def theta_for(law, params, s) -> np.ndarray:
    """Inverse of scale x transform: dimensionless theta (P_MAX,) for physical parameters."""
    v = np.asarray([params[k] for k in rom.get_law(law).parameters], float) / law_scale(law, s)
    out = np.zeros(P_MAX)
    if law in ("linear_stiffness", "mass_change"):
        out[0] = np.log1p(max(v[0], -0.999))
    elif law in ("viscous_damping", "quadratic_stiffness", "cubic_stiffness"):
        out[0] = v[0]
    elif law in ("coulomb_friction", "quadratic_damping"):
        out[0] = _sp_inv(max(v[0], 1e-9))
    elif law == "bilinear_stiffness":
        g = min(max(v[0], 1e-6), 1 - 1e-6)
        out[:2] = [_logit(g), _sp_inv(max(v[1], 1e-9))]
    elif law == "bouc_wen":
        a = min(max(v[1], 1e-6), 1 - 1e-6)
        beta = max(v[2], 1e-9)
        out[:4] = [_sp_inv(max(v[0], 1e-9)), _logit(a), _sp_inv(beta), np.arctanh(np.clip(v[3] / beta, -0.999, 0.999))]
    return out


P_MAX = 4  # longest parameter vector among the fitted laws (bouc_wen)
SWITCH_LAWS = ("none",) + FITTED_LAWS


def _transform_switched(law_index, theta):
    branches = [lambda t: jnp.zeros(P_MAX, t.dtype)]
    for law in FITTED_LAWS:
        branches.append(lambda t, law=law: jnp.zeros(P_MAX, t.dtype).at[: len(rom.get_law(law).parameters)].set(
            jnp.atleast_1d(_transform(law, t[: len(rom.get_law(law).parameters)]))))
    return jax.lax.switch(law_index, branches, theta)


def _problem_data(problem: FitProblem) -> dict:
    """The arrays of a problem (a pytree): the compiled fit is then reused for every problem of equal shapes."""
    m = problem.model
    phi = np.asarray(m.phi)
    in_idx = np.zeros(0, int) if problem.in_idx is None else np.asarray(problem.in_idx)
    lengths = [y.shape[0] for y in problem.y_train]
    return {"omega": m.omega, "zeta": m.zeta, "phi": m.phi, "quadratic": m.quadratic, "cubic": m.cubic,
            **_joined("train", problem.loads_train, problem.y_train, problem.start_train, always=True),
            **_joined("val", problem.loads_val, problem.y_val),
            "start_pos_train": jnp.asarray(np.concatenate([[0], np.cumsum(lengths)[:-1]]).astype(np.int32)),
            "sel": jnp.asarray(problem.sel), "sigma": jnp.asarray(problem.sigma),
            "phi_in": jnp.asarray(phi[in_idx]),
            "in_scale": jnp.asarray(np.ones(0) if problem.in_scale is None else problem.in_scale),
            "init_scale": jnp.asarray(np.ones(2 * m.n_modes) if problem.init_scale is None else problem.init_scale),
            "dt": jnp.asarray(problem.dt)}


def _joined(which, loads, ys, starts: list | None = None, always=False):
    """Recordings joined in time, with a restart flag at each start (one scan for all).

    ``starts``: per record (q0, v0) to restart from (else rest), as (T, l) arrays
    that are zero except at the record starts."""
    if not ys:
        return {f"loads_{which}": None, f"y_{which}": None, f"restart_{which}": None}
    restart = np.concatenate([np.eye(1, y.shape[0], 0, dtype=bool)[0] for y in ys])
    out = {f"loads_{which}": jnp.concatenate([jnp.asarray(x) for x in loads]),
           f"y_{which}": jnp.concatenate([jnp.asarray(y) for y in ys]),
           f"restart_{which}": jnp.asarray(restart)}
    if starts is not None or always:
        starts = starts or [None] * len(ys)
        n_modes = np.asarray(loads[0]).shape[1]
        qs, vs = [], []
        for y, st in zip(ys, starts):
            q = np.zeros((y.shape[0], n_modes))
            v = np.zeros((y.shape[0], n_modes))
            if st is not None:
                q[0], v[0] = st
            qs.append(q)
            vs.append(v)
        out[f"q_start_{which}"] = jnp.asarray(np.concatenate(qs))
        out[f"v_start_{which}"] = jnp.asarray(np.concatenate(vs))
    return out


def channel_outputs(model, sel, q, v, a_phys):
    """Measured quantities (T, n_out) from modal q, v (T, l) and physical accelerations (T, n_dof)."""
    phi = np.asarray(model.phi)
    full = np.concatenate([np.asarray(q) @ phi.T, np.asarray(v) @ phi.T, np.asarray(a_phys)], axis=1)
    return full[:, sel]


def segment_problem(problem: FitProblem, q_base, v_base, out_base, budget: int = 6000, n_segments: int = 4,
                    ) -> FitProblem | None:
    """A shorter screening problem cut from long training records (None if they are short).

    ``n_segments`` windows spread evenly over the records (so every amplitude
    level of a stepped test is seen), ``budget`` samples in all; the first one
    starts at t = 0 from rest like the record, every later one from the modal
    state of the model so far's free run there (the baseline's in the first
    round, :func:`lane_states` later; ``q_base``/``v_base``: its (T, l)
    modal displacements and velocities per record, ``out_base`` its measured
    quantities) corrected by a least-squares fit of the linear free response to
    the recorded output error over the first two periods of the lowest mode.
    No validation records: the screening only ranks (law, DOF) pairs; they are
    refitted on the full records.
    """
    lengths = [y.shape[0] for y in problem.y_train]
    total = sum(lengths)
    if total <= 2 * budget:
        return None
    model = problem.model
    n_modes = model.n_modes
    counts = [max(1, int(round(n_segments * n / total))) for n in lengths]
    seg_len = budget // sum(counts)
    if seg_len < 64 * n_modes:
        return None
    omega, zeta = np.asarray(model.omega), np.asarray(model.zeta)
    t_low = 2 * np.pi / float(np.min(omega))
    window = int(min(seg_len, max(16 * n_modes, 2 * t_low / problem.dt)))
    basis = _free_response_basis(model, problem.sel, problem.sigma, omega, zeta, problem.dt, window)
    loads, ys, starts = [], [], []
    for i, n in enumerate(lengths):
        k = counts[i]
        for j in range(k):
            s = int(round(j * (n - seg_len) / max(1, k - 1))) if k > 1 else 0
            loads.append(problem.loads_train[i][s:s + seg_len])
            y_seg = np.asarray(problem.y_train[i][s:s + seg_len])
            ys.append(y_seg)
            if s == 0:
                starts.append(None)
                continue
            q0 = np.asarray(q_base[i][s])
            v0 = np.asarray(v_base[i][s])
            err = y_seg[:window] - np.asarray(out_base[i][s:s + window])
            delta = np.linalg.lstsq(basis, (err / problem.sigma).ravel(), rcond=1e-10)[0]
            starts.append((q0 + delta[:n_modes], v0 + delta[n_modes:]))
    return FitProblem(model, problem.dt, loads, ys, [], [], problem.sel, problem.sigma, problem.dof_scales,
                      problem.refit_linear, problem.substeps, starts, problem.in_idx, problem.in_scale,
                      problem.init_scale, problem.n_slots)


def _free_response_basis(model, sel, sigma, omega, zeta, dt, window):
    """(window * n_out, 2l) whitened measured quantities of the linear free response to unit q0_j / v0_j."""
    import integrators as itg

    a = np.asarray(itg.transition_matrix(jnp.asarray(omega), jnp.asarray(zeta), dt))  # (l, 2, 2)
    n_modes = omega.size
    powers = np.empty((window, n_modes, 2, 2))
    powers[0] = np.eye(2)
    for k in range(1, window):
        powers[k] = np.einsum("lij,ljk->lik", a, powers[k - 1])
    phi = np.asarray(model.phi)
    n = phi.shape[0]
    cols = []
    for j in (0, 1):  # response to a unit initial displacement (j=0) / velocity (j=1)
        qq = powers[:, :, 0, j]
        vv = powers[:, :, 1, j]
        aa = -2 * zeta * omega * vv - omega**2 * qq  # free response: no load
        kinds = sel // n
        rows = phi[sel % n] / np.asarray(sigma)[:, None]  # (n_out, l)
        per = np.where(kinds[None, :, None] == 0, qq[:, None, :],
                       np.where(kinds[None, :, None] == 1, vv[:, None, :], aa[:, None, :])) * rows[None]
        cols.append(per)  # (window, n_out, l)
    return np.concatenate(cols, axis=2).reshape(window * sel.size, 2 * n_modes)


@dataclass(frozen=True)
class _Static:
    K: int
    n_modes: int
    n_in: int
    n_out: int
    R: int
    substeps: int
    need_a: bool
    linear_free: bool = True  # frequencies, damping, input scale among the fitted parameters (refit_linear)


def _outputs_from_data(data, which: str, st: _Static):
    """x (n_free), args (theta_base, free_idx, law_idx, rows, scales, eps) -> (measured quantities (T, n_out)
    without the output offsets, the offsets' values (n_out,), modal q, v (T, l)) of the free run."""
    from ._augmented import integrate_terms, terms_acceleration

    l = st.n_modes
    L = Layout(st.K, l, st.n_in, st.n_out, st.R)
    n_dof = data["phi"].shape[0]
    model = rom.ModalROM(data["omega"], data["zeta"], data["phi"], tuple(f"d{i}" for i in range(n_dof)),
                         data["quadratic"], data["cubic"])
    phi, sel, dt = data["phi"], data["sel"], data["dt"]

    def outputs(x, args):
        base, free_idx, law_idx, rows, scales, eps = args
        theta = base.at[free_idx].set(x)
        th_terms = theta[L.terms].reshape(st.K, P_MAX)
        values = scales * jax.vmap(_transform_switched)(law_idx, th_terms)
        # held linear parameters are read from ``base``, so no tangent runs through the solver's coefficients
        # (matrix exponentials) or the time loop's linear propagation: a smaller program and a cheaper step
        lin_src = theta if st.linear_free else base
        lin = lin_src[L.lin]
        om = data["omega"] * jnp.exp(lin[:l])
        ze = data["zeta"] * jnp.exp(lin[l:])
        loads = jnp.exp(lin_src[L.scale]) * data["loads_" + which]
        if st.n_in:
            loads = loads + (data["in_scale"] * theta[L.in_off]) @ data["phi_in"]
        if which == "train":
            init = theta[L.init].reshape(st.R, 2 * l) * data["init_scale"]
            pos = data["start_pos_train"]
            q_start = data["q_start_train"].at[pos].add(init[:, :l])
            v_start = data["v_start_train"].at[pos].add(init[:, l:])
        else:
            q_start = v_start = None
        q, v, z = integrate_terms(om, ze, model.gamma, SWITCH_LAWS, law_idx, values, rows, eps, loads, dt,
                                  st.substeps, data["restart_" + which], q_start, v_start)
        parts = [q @ phi.T, v @ phi.T]
        if st.need_a:
            acc = terms_acceleration(om, ze, model.gamma, SWITCH_LAWS, law_idx, values, rows, eps, q, v, loads,
                                     dt / st.substeps, z)
            parts.append(acc @ phi.T)
        else:
            parts.append(jnp.zeros_like(parts[0]))
        return jnp.concatenate(parts, axis=1)[:, sel], data["sigma"] * theta[L.out_off], q, v

    return outputs


def _residual_from_data(data, which: str, st: _Static):
    """x (n_free), args (theta_base, free_idx, law_idx, rows, scales, eps) -> whitened residuals."""
    outputs = _outputs_from_data(data, which, st)

    def residual(x, args):
        out, offsets, _, _ = outputs(x, args)
        return _whitened(data, which, out, offsets).ravel()

    return residual


def _whitened(data, which, out, offsets):
    """(model - recording) / sigma, a non-finite entry (a diverged run) replaced by 1e6."""
    r = (out + offsets - data["y_" + which]) * (1.0 / data["sigma"])
    return jnp.where(jnp.isfinite(r), r, 1e6)


@functools.partial(jax.jit, static_argnames=("st", "n_dev"))
def _fit_lanes(data, x0, base, free_idx, law_idx, rows, scales, eps, max_steps, *, st, n_dev=1):
    """Every lane's LM fit (vmap); ``max_steps`` (N,) per lane (0 for padding lanes: a device whose lanes
    are all padding does no LM step).  With ``n_dev`` > 1 the lanes are split over that many local devices
    (``shard_map``: each device runs the same vmapped fit on its share, no communication), so each lane's
    result is the one it gets alone."""
    if n_dev == 1:
        return _fit_lanes_local(data, x0, base, free_idx, law_idx, rows, scales, eps, max_steps, st)
    from jax.sharding import Mesh
    from jax.sharding import PartitionSpec as P

    mesh = Mesh(np.array(jax.local_devices()[:n_dev]), ("lanes",))

    def local(lanes, shared):
        return _fit_lanes_local(shared[0], lanes[0], lanes[1], shared[1], *lanes[2:], st=st)

    return jax.shard_map(local, mesh=mesh, in_specs=(P("lanes"), P()), out_specs=P("lanes"), check_vma=False)(
        (x0, base, law_idx, rows, scales, eps, max_steps), (data, free_idx))


def _fit_lanes_local(data, x0, base, free_idx, law_idx, rows, scales, eps, max_steps, st):
    fn_t = _residual_from_data(data, "train", st)
    has_val = data["y_val"] is not None
    fn_v = _residual_from_data(data, "val", st) if has_val else None
    sig = data["sigma"]

    def metrics(x, rt, args):  # rt: the fit's own training residuals at x (no second training run)
        rt = rt.reshape(-1, sig.shape[0])
        if fn_v is None:
            rv = jnp.full_like(rt[:1], jnp.nan)
        else:
            rv = fn_v(x, args).reshape(-1, sig.shape[0])
        return jnp.concatenate([jnp.stack([jnp.sum(rt**2), jnp.sum(rv**2)]),
                                jnp.sum((rt * sig) ** 2, axis=0), jnp.sum((rv * sig) ** 2, axis=0)])

    def one(x, b, li, rw, sc, e, ms):
        args = (b, free_idx, li, rw, sc, e)
        fit = levenberg_marquardt(fn_t, x, args, max_steps=ms)
        return b.at[free_idx].set(fit.theta), metrics(fit.theta, fit.residuals, args), fit.converged, fit.steps

    return jax.vmap(one)(x0, base, law_idx, rows, scales, eps, max_steps)


def simulate_problem(problem: FitProblem, theta, lane, which="train"):
    """Whitened residuals (T, n_out) of one lane at the full parameter vector ``theta`` (for the views)."""
    return np.asarray(_run_lane(problem, theta, lane, which)[0]).reshape(-1, problem.n_out)


def lane_states(problem: FitProblem, theta, lane):
    """Per training record: the lane's free run at ``theta`` as (modal q (T, l), v (T, l), measured quantities
    (T, n_out) without the output offsets) -- the states a later round's screening segments start from."""
    _, out, q, v = _run_lane(problem, theta, lane, "train")
    cuts = np.cumsum([y.shape[0] for y in problem.y_train])[:-1]
    return [tuple(part) for part in zip(*(np.split(np.asarray(x), cuts) for x in (q, v, out)))]


def _run_lane(problem, theta, lane, which):
    return _run_at(_problem_data(problem), jnp.asarray(theta), jnp.asarray(lane["law_idx"], jnp.int32),
                   jnp.asarray(lane["rows"]), jnp.asarray(lane["scales"]), jnp.asarray(lane["eps"]),
                   st=_static(problem), which=which)


@functools.partial(jax.jit, static_argnames=("st", "which"))
def _run_at(data, theta, law_idx, rows, scales, eps, *, st, which):
    """(whitened residuals, measured quantities without offsets, q, v) of one free run (one compile for both)."""
    fn = _outputs_from_data(data, which, st)
    free = jnp.full(1, theta.shape[0] - 1, jnp.int32)  # the dummy entry: nothing free
    out, offsets, q, v = fn(theta[free], (theta, free, law_idx, rows, scales, eps))
    return _whitened(data, which, out, offsets), out, q, v


def _static(problem: FitProblem) -> _Static:
    L = problem.layout()
    return _Static(L.K, L.l, L.n_in, L.n_out, L.R, problem.substeps, problem.need_a, bool(problem.refit_linear))


@dataclass
class CandidateFit:
    """One fitted set of terms (the newest one named) with the baseline's refitted parameters and its errors."""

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
    terms: list = field(default_factory=list)  # every term: dict(law, dof, parameters, smoothing)
    input_scale: float = 1.0
    output_offsets: list | None = None
    theta: np.ndarray | None = None  # full parameter vector (continues a fit)
    lane: dict | None = None
    aic_c: float = float("nan")
    n_samples_train: int = 0
    n_samples_validation: int = 0
    reduced_from: str | None = None  # the law this one replaced by the parsimony rule

    @property
    def residual_over_noise_train(self) -> float:
        return float(np.sqrt(self.chi2_train / max(self.n_samples_train, 1)))

    @property
    def residual_over_noise_validation(self) -> float:
        if not self.n_samples_validation or not np.isfinite(self.chi2_validation):
            return float("nan")
        return float(np.sqrt(self.chi2_validation / self.n_samples_validation))

    def extra_forces(self, scale: float = 1.0) -> list:
        out = []
        for t in self.terms:
            params = dict(t["parameters"])
            for k in params:  # force magnitudes (every parameter but a gap) follow the folded input scale
                if k != "gap":
                    params[k] = params[k] / scale
            out.append(rom.ExtraForce(t["law"], t["dof"], smoothing=t["smoothing"], **params))
        return out

    def extra_force(self) -> rom.ExtraForce:
        return rom.ExtraForce(self.name, self.dof, smoothing=self.smoothing, **self.parameters)

    def base_model(self, model, fold_scale: bool = False):
        th = np.zeros(2 * model.n_modes) if self.linear_theta is None else np.asarray(self.linear_theta)
        l = model.n_modes
        phi = np.asarray(model.phi) * (np.sqrt(self.input_scale) if fold_scale else 1.0)
        if self.linear_theta is None and not fold_scale:
            return model
        return rom.ModalROM(np.asarray(model.omega) * np.exp(th[:l]), np.asarray(model.zeta) * np.exp(th[l:]),
                            phi, model.dofs, model.quadratic, model.cubic, model.meta)

    def augmented(self, model) -> rom.AugmentedROM:
        """The repaired model: every term, the input scale folded in exactly.

        A load scale s is the same structure with mode shapes x sqrt(s) (mass / s)
        and every extra-force magnitude / s; outputs are unchanged.  Fitted output
        offsets are sensor biases, kept in ``meta['diagnosis_output_offsets']``.
        """
        fold = abs(self.input_scale - 1.0) > 1e-12
        base = self.base_model(model, fold_scale=fold)
        if self.output_offsets is not None and np.any(np.asarray(self.output_offsets) != 0):
            meta = dict(base.meta)
            meta["diagnosis_output_offsets"] = list(map(float, self.output_offsets))
            base = rom.ModalROM(base.omega, base.zeta, base.phi, base.dofs, base.quadratic, base.cubic, meta)
        return rom.AugmentedROM(base, self.extra_forces(self.input_scale if fold else 1.0))

    def to_dict(self) -> dict:
        def fin(x):
            return None if x is None or not np.isfinite(x) else float(x)

        return {"name": self.name, "dof": self.dof, "parameters": self.parameters,
                "nrmse_train": fin(self.nrmse_train), "nrmse_validation": fin(self.nrmse_validation),
                "chi2_train": fin(self.chi2_train), "chi2_validation": fin(self.chi2_validation),
                "bic": fin(self.bic), "aicc": fin(self.aic_c),
                "n_parameters": self.n_parameters, "converged": self.converged, "steps": self.steps,
                "terms": self.terms, **({"reduced_from": self.reduced_from} if self.reduced_from else {})}


def _energy(y_list):
    return float(sum(np.sum(np.asarray(y) ** 2) for y in y_list))


class BatchFitter:
    """All lanes (laws x DOFs x starts, with the same free-parameter count) through ONE compiled LM.

    ``fit(lanes, free_idx)`` takes a fixed number of lanes (padded) so the compiled
    function is reused for every law, round and refinement pass of a problem's shapes;
    the lanes of a call are split over ``n_dev`` local devices (default: all of them).
    """

    def __init__(self, problem: FitProblem, n_lanes: int, n_free: int = 0, n_dev: int | None = None):
        self.problem = problem
        # lanes are split over the local devices (one CPU device per core after rom.configure()): the lane
        # count per call is rounded up to a multiple of the device count (padding lanes repeat the last one)
        self.n_dev = max(1, min(len(jax.local_devices()), n_lanes)) if n_dev is None else int(n_dev)
        self.n_lanes = -(-n_lanes // self.n_dev) * self.n_dev
        self.n_free = n_free  # free-index vectors are padded to this length (one compile for every pass)
        self._data = _problem_data(problem)
        self._st = _static(problem)

    def fit(self, lanes, free_idx, max_steps):
        """lanes: dicts(theta (N,), law_idx (K,), rows (K,l), scales (K,P), eps (K,)) -> (theta, metrics, ok, steps)."""
        n = len(lanes)
        if n == 0:
            return [], np.zeros((0, 2)), [], []
        free_idx = np.asarray(free_idx, np.int32)
        L = self.problem.layout()
        if not self.problem.refit_linear and np.isin(free_idx, np.r_[np.arange(L.lin.start, L.lin.stop), L.scale]).any():
            raise ValueError("free_idx frees frequencies, damping or the input scale of a problem with "
                             "refit_linear=False (they are held at the lane's values)")
        dummy = L.size - 1
        free_idx = np.concatenate([free_idx, np.full(max(0, self.n_free - free_idx.size), dummy, np.int32)])
        padded = lanes + [lanes[-1]] * (-n % self.n_lanes)
        steps = np.where(np.arange(len(padded)) < n, int(max_steps), 0)  # padding lanes take no step
        res = [[], [], [], []]
        for start in range(0, len(padded), self.n_lanes):
            chunk = padded[start:start + self.n_lanes]

            def stack(k, dt: DTypeLike = float, chunk=chunk):
                return jnp.asarray(np.asarray([c[k] for c in chunk], dtype=dt))

            base = stack("theta")
            out = _fit_lanes(self._data, base[:, free_idx], base, jnp.asarray(free_idx),
                             stack("law_idx", np.int32), stack("rows"), stack("scales"), stack("eps"),
                             jnp.asarray(steps[start:start + self.n_lanes], jnp.int32), st=self._st,
                             n_dev=self.n_dev)
            for r, o in zip(res, out):
                r.append(np.asarray(o))
        return tuple(np.concatenate(r)[:n] for r in res)


def empty_lane(problem: FitProblem) -> dict:
    """A lane with every slot ``none`` and the baseline's parameters at their given values."""
    L = problem.layout()
    l = problem.model.n_modes
    return dict(theta=np.zeros(L.size), law_idx=np.zeros(L.K, np.int32), rows=np.zeros((L.K, l)),
                scales=np.ones((L.K, P_MAX)), eps=np.zeros(L.K), laws=["none"] * L.K, dofs=[None] * L.K)


def with_term(problem: FitProblem, lane: dict, slot: int, law: str, dof, theta=None) -> dict:
    """A copy of ``lane`` with ``law`` at ``dof`` in ``slot`` (theta: its P_MAX dimensionless values)."""
    lane = {k: (np.array(v, copy=True) if isinstance(v, np.ndarray) else list(v) if isinstance(v, list) else v)
            for k, v in lane.items()}
    model = problem.model
    sc = np.ones(P_MAX)
    if law != "none":
        s = problem.dof_scales[dof]
        ls = law_scale(law, s)
        sc[: ls.size] = ls
        lane["rows"][slot] = np.asarray(model.phi)[model.dof_index(dof)]
        lane["eps"][slot] = law_smoothing(law, s)
    else:
        lane["rows"][slot] = 0.0
        lane["eps"][slot] = 0.0
    lane["scales"][slot] = sc
    lane["law_idx"][slot] = SWITCH_LAWS.index(law)
    lane["laws"][slot] = law
    lane["dofs"][slot] = None if law == "none" else dof
    lane["theta"][slot * P_MAX:(slot + 1) * P_MAX] = 0.0 if theta is None else np.asarray(theta, float)
    return lane


def lanes_for(problem: FitProblem, law: str, dofs, base_lane: dict, slot: int):
    """Starting lanes for ``law`` at each DOF in ``slot`` of ``base_lane`` (several starts each)."""
    out = []
    for d in dofs:
        for th in ([np.zeros(P_MAX)] if law == "none" else _starts(law)):
            full = np.zeros(P_MAX)
            full[: th.size] = th
            out.append(with_term(problem, base_lane, slot, law, d, full))
    return out


def transfer(lane: dict, src: FitProblem, dst: FitProblem, fill=None) -> dict:
    """The lane's terms and linear parameters carried from one problem's layout to another's.

    Offsets and initial states that ``src`` does not share with ``dst`` (segments against whole records) are
    taken from ``fill`` (a full parameter vector of ``dst``, the model so far), else zero."""
    a, b = src.layout(), dst.layout()
    out = dict(lane)
    th = np.zeros(b.size) if fill is None else np.array(fill, float, copy=True)
    th[b.terms] = np.asarray(lane["theta"])[a.terms]
    th[b.lin] = np.asarray(lane["theta"])[a.lin]
    th[b.scale] = np.asarray(lane["theta"])[a.scale]
    if a.n_in == b.n_in and a.n_out == b.n_out:
        th[b.in_off] = np.asarray(lane["theta"])[a.in_off]
        th[b.out_off] = np.asarray(lane["theta"])[a.out_off]
    if a.R == b.R:
        th[b.init] = np.asarray(lane["theta"])[a.init]
    out["theta"] = th
    return out


def candidate_from_lane(problem: FitProblem, lane, theta, m, ok, steps, free_idx, seconds=0.0) -> CandidateFit:
    """CandidateFit of a fitted lane; ``free_idx`` the fit's free entries (their count enters BIC, AICc)."""
    L = problem.layout()
    theta = np.asarray(theta)
    n_out = problem.n_out
    chi2_t, chi2_v = float(m[0]), float(m[1])
    sse_t, sse_v = np.asarray(m[2:2 + n_out]), np.asarray(m[2 + n_out:2 + 2 * n_out])
    w_t = problem.channel_weights(problem.y_train)
    nv = float(np.sqrt(np.sum(sse_v * problem.channel_weights(problem.y_val)))) if problem.y_val else float("nan")
    n = problem.n_train
    terms, slots = [], []
    n_law = 0
    for k in range(L.K):
        law = lane["laws"][k]
        if law == "none":
            continue
        spec = rom.get_law(law)
        values = np.asarray(lane["scales"][k]) * np.asarray(
            _transform_switched(SWITCH_LAWS.index(law), jnp.asarray(theta[k * P_MAX:(k + 1) * P_MAX])))
        terms.append({"law": law, "dof": lane["dofs"][k],
                      "parameters": {p: float(v) for p, v in zip(spec.parameters, values)},
                      "smoothing": float(lane["eps"][k])})
        slots.append(k)
        n_law += len(spec.parameters)
    p = n_free_params(lane, free_idx, L)
    chi = max(chi2_t, 1e-300)
    bic = n * np.log(chi / n) + p * np.log(n)
    aicc = n * np.log(chi / n) + 2 * p + 2 * p * (p + 1) / max(n - p - 1, 1)
    newest = lane.get("newest")
    top = terms[slots.index(newest)] if newest in slots else (terms[-1] if terms else None)
    lin = theta[L.lin]
    return CandidateFit(
        name=top["law"] if top else "none", dof=top["dof"] if top else None,
        parameters=dict(top["parameters"]) if top else {}, n_parameters=n_law, chi2_train=chi2_t,
        nrmse_train=float(np.sqrt(np.sum(sse_t * w_t))), nrmse_validation=nv, chi2_validation=chi2_v,
        bic=float(bic), smoothing=float(top["smoothing"]) if top else 0.0,
        linear_theta=lin.tolist() if problem.refit_linear else None, converged=bool(ok), steps=int(steps),
        seconds=seconds, terms=terms, input_scale=float(np.exp(theta[L.scale])),
        output_offsets=(problem.sigma * theta[L.out_off]).tolist(), theta=theta,
        lane=dict(lane, theta=theta), aic_c=float(aicc), n_samples_train=n,
        n_samples_validation=int(sum(y.size for y in problem.y_val)))


def n_free_params(lane, free_idx, L: Layout) -> int:
    """Free parameters that matter: entries of the free index that a law (or the baseline) uses."""
    p = 0
    for i in set(int(i) for i in np.asarray(free_idx)):
        if i == L.size - 1:
            continue
        if i < L.terms.stop:
            law = lane["laws"][i // P_MAX]
            p += int(law != "none" and i % P_MAX < len(rom.get_law(law).parameters))
        else:
            p += 1
    return p
