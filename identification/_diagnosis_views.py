"""Views of a simulation-recording mismatch: noise floor, windows, spectra, restoring force.

All functions are plain numpy/scipy on the recorded and simulated arrays; they
locate a mismatch (where, when, at which frequencies and amplitudes) but do not
decide what physics is missing -- that verdict comes from refitted simulations
(:mod:`identification._diagnosis_candidates`).
"""

from __future__ import annotations

from typing import Any, cast

import numpy as np
from scipy import signal


def nrmse(y_sim, y_rec) -> float:
    """sqrt(sum of squared error) / sqrt(sum of squared recording), pooled over channels (and recordings)."""
    if isinstance(y_sim, (list, tuple)):
        num = sum(float(np.sum((np.asarray(a) - np.asarray(b)) ** 2)) for a, b in zip(y_sim, y_rec))
        den = sum(float(np.sum(np.asarray(b) ** 2)) for b in y_rec)
    else:
        num = float(np.sum((np.asarray(y_sim) - np.asarray(y_rec)) ** 2))
        den = float(np.sum(np.asarray(y_rec) ** 2))
    return float(np.sqrt(num / den)) if den > 0 else float("nan")


def _welch(x, fs, nperseg):
    return signal.welch(x, fs=fs, nperseg=nperseg, axis=0, detrend="constant")


def noise_std(y, dt, band=(0.7, 0.98), nperseg=None) -> np.ndarray:
    """Per-channel white measurement-noise standard deviation estimated from the data.

    The structural response rolls off (at least as f^-2 above the excited
    band, f^-4 above the last mode), so the upper part of the spectrum
    (``band`` as fractions of the Nyquist frequency) holds only noise.  The mean
    one-sided PSD there, with narrow lines (> 3x the band median) left out,
    times the Nyquist bandwidth is the noise variance.  If the response itself
    is above noise there, the estimate is an upper bound (a bigger floor makes
    the diagnosis more conservative, never a false alarm).
    """
    y = np.asarray(y, dtype=float)
    if y.ndim == 1:
        y = y[:, None]
    fs = 1.0 / dt
    nperseg = nperseg or int(min(1024, max(64, y.shape[0] // 16)))
    f, p = _welch(y, fs, nperseg)
    nyq = fs / 2
    sel = (f >= band[0] * nyq) & (f <= band[1] * nyq)
    out = []
    for c in range(y.shape[1]):
        pc = p[sel, c]
        med = np.median(pc)
        keep = pc[pc <= 3.0 * med] if med > 0 else pc
        out.append(np.sqrt(np.mean(keep) * nyq))
    return np.asarray(out)


def merge_intervals(mask, x):
    """Contiguous runs of True in ``mask`` as [x_start, x_end] pairs."""
    out = []
    mask = np.asarray(mask, bool)
    if not mask.any():
        return out
    edges = np.diff(np.concatenate([[0], mask.astype(int), [0]]))
    starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1) - 1
    for s, e in zip(starts, ends):
        out.append([float(x[s]), float(x[e])])
    return out


def residual_windows(residual, sigma, dt, ratio=2.0, n_windows=100):
    """Time windows (s) where the residual RMS exceeds ``ratio`` x the noise floor.

    Returns (windows_s, window_centres, window_ratio) with the per-window
    residual/noise RMS ratio pooled over channels.
    """
    r = np.asarray(residual) / np.asarray(sigma)[None, :]
    n = r.shape[0]
    w = max(20, n // n_windows)
    m = n // w
    if m == 0:
        return [], np.zeros(0), np.zeros(0)
    blocks = np.sqrt(np.mean(r[: m * w].reshape(m, w, -1) ** 2, axis=(1, 2)))
    t_start = np.arange(m) * w * dt
    mask = blocks > ratio
    wins = merge_intervals(mask, t_start)
    wins = [[a, b + w * dt] for a, b in wins]
    return wins, t_start + 0.5 * w * dt, blocks


def residual_spectrum(residual, sigma, dt, nperseg=None):
    """(f Hz, residual PSD summed over noise-normalised channels, noise level = 2/fs per channel)."""
    r = np.asarray(residual) / np.asarray(sigma)[None, :]
    nperseg = nperseg or int(min(1024, max(64, r.shape[0] // 16)))
    f, p = _welch(r, 1.0 / dt, nperseg)
    return f, p.sum(axis=1), 2.0 * dt * r.shape[1]


def residual_bands(residual, sigma, dt, ratio=10.0):
    """Frequency bands (Hz) where the residual PSD exceeds ``ratio`` x the noise PSD."""
    f, p, floor = residual_spectrum(residual, sigma, dt)
    return merge_intervals(p > ratio * floor, f)


def frf_peaks(u, y, dt, n_peaks=4, nperseg=None):
    """Resonance frequencies (Hz) of the H1 FRF magnitude summed over outputs (largest input)."""
    u = np.asarray(u)
    y = np.asarray(y)
    j = int(np.argmax(np.std(u, axis=0)))
    nperseg = nperseg or int(min(2048, max(128, u.shape[0] // 8)))
    f, puu = signal.welch(u[:, j], fs=1 / dt, nperseg=nperseg)
    _, puy = signal.csd(u[:, j][:, None], y, fs=1 / dt, nperseg=nperseg, axis=0)
    h = np.abs(puy / np.maximum(puu[:, None], 1e-300)).sum(axis=1)
    peaks, props = signal.find_peaks(h, prominence=0.05 * h.max())
    order = np.argsort(props["prominences"])[::-1][:n_peaks]
    return np.sort(f[peaks[order]]), f, h


def frf_mismatch(u, y_rec, y_sim, dt):
    """Shift of the FRF resonances of the recording against the simulation (Hz)."""
    pr, f, h_rec = frf_peaks(u, y_rec, dt)
    ps, _, h_sim = frf_peaks(u, y_sim, dt)
    shifts = []
    for fs_ in ps:
        if pr.size:
            k = int(np.argmin(np.abs(pr - fs_)))
            shifts.append(float(pr[k] - fs_))
    return {"peaks_sim_hz": ps.tolist(), "peaks_rec_hz": pr.tolist(), "shift_hz": shifts,
            "f": f, "h_rec": h_rec, "h_sim": h_sim}


def amplitude_profile(y_dof, residual, sigma, n_bins=8, ratio=2.0):
    """Residual/noise RMS ratio in bins of |y| at a DOF; the |y| range where it exceeds ``ratio``."""
    a = np.abs(np.asarray(y_dof))
    r = np.sqrt(np.mean((np.asarray(residual) / np.asarray(sigma)[None, :]) ** 2, axis=1))
    edges = np.quantile(a, np.linspace(0, 1, n_bins + 1))
    idx = np.clip(np.searchsorted(edges, a, side="right") - 1, 0, n_bins - 1)
    prof = np.array([np.sqrt(np.mean(r[idx == b] ** 2)) if np.any(idx == b) else 0.0 for b in range(n_bins)])
    hot = np.flatnonzero(prof > ratio)
    rng = [float(edges[hot.min()]), float(edges[hot.max() + 1])] if hot.size else None
    return rng, edges, prof


# ------------------------------------------------------------ restoring force
def modal_states(model, y, dt, window=None) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
    """Smoothed q, q', q'' from the measured y (least squares through phi; Savitzky-Golay)."""
    phi = np.asarray(model.phi)
    pinv = np.linalg.pinv(phi)
    q = np.asarray(y) @ pinv.T
    f_max = float(np.max(np.asarray(model.omega))) / (2 * np.pi)
    if window is None:
        window = int(0.5 / (f_max * dt)) | 1
        window = max(window, 7)
    window = min(window, (q.shape[0] // 2) * 2 - 1)
    kw: dict[str, Any] = dict(window_length=window, polyorder=4 if window > 5 else 2, axis=0, delta=dt)
    # scipy is unannotated (pyright infers an array-API union for savgol_filter): ndarrays of q's shape here
    return cast(tuple[np.ndarray, np.ndarray, np.ndarray, int],
                (signal.savgol_filter(q, deriv=0, **kw), signal.savgol_filter(q, deriv=1, **kw),
                 signal.savgol_filter(q, deriv=2, **kw), window))


def restoring_force(model, rec_y, forces, dt, window=None):
    """Masri-Caughey view: extra physical force needed at each DOF to satisfy the modal equations.

    The modal equation error e(t) = q'' + 2 zeta omega q' + omega^2 q + gamma(q) - phi^T f
    is what an extra force f_x at DOF d would have to supply: e = phi_d f_x.  Per
    DOF, f_x = phi_d . e / |phi_d|^2 and ``explained`` is the share of |e|^2 that
    direction carries (1 for every DOF in a one-mode model: DOFs then cannot be told apart).
    Needs at least as many measured DOFs as modes.
    """
    phi = np.asarray(model.phi)
    q, v, a, window = modal_states(model, rec_y, dt, window)
    kw: dict[str, Any] = dict(window_length=window, polyorder=4 if window > 5 else 2, axis=0)
    f_s = signal.savgol_filter(np.asarray(forces), deriv=0, **kw)
    om = np.asarray(model.omega)
    ze = np.asarray(model.zeta)
    import jax

    gamma = np.asarray(jax.vmap(model.gamma)(q)) if not model.is_linear else 0.0
    err = a + 2 * ze * om * v + om**2 * q + gamma - f_s @ phi
    trim = slice(window, q.shape[0] - window)  # edges of the smoothing window are biased
    err, q, v, a = err[trim], q[trim], v[trim], a[trim]
    total = float(np.sum(err**2)) or 1.0
    out = {}
    for d, name in enumerate(model.dofs):
        row = phi[d]
        nr = float(row @ row)
        fx = -(err @ row) / nr if nr > 0 else np.zeros(err.shape[0])  # sign: force ON the structure
        out[name] = {
            "force": fx, "y": q @ row, "v": v @ row, "a": a @ row,
            "explained": float(np.sum((err @ row) ** 2) / nr / total) if nr > 0 else 0.0,
        }
    return out


SINDY_FEATURES = ("linear_stiffness", "viscous_damping", "quadratic_stiffness", "cubic_stiffness",
                  "coulomb_friction", "quadratic_damping", "mass_change")


def sindy_proposal(rf: dict, threshold=0.1):
    """Sequentially thresholded least squares of the restoring force on the library terms.

    Returns the library terms ranked by their share of the explained force
    variance (a proposal only; the verdict comes from refitted simulations).
    """
    y, v, a, fx = rf["y"], rf["v"], rf["a"], rf["force"]
    vs = np.std(v) or 1.0
    cols = {
        "linear_stiffness": -y, "viscous_damping": -v, "quadratic_stiffness": -y**2,
        "cubic_stiffness": -y**3, "coulomb_friction": -np.tanh(v / (0.05 * vs)),
        "quadratic_damping": -np.abs(v) * v, "mass_change": -a,
    }
    names = list(cols)
    X = np.column_stack([cols[n] for n in names])
    scale = np.std(X, axis=0)
    scale[scale == 0] = 1.0
    Xn = X / scale
    active = np.ones(len(names), bool)
    coef = np.zeros(len(names))
    for _ in range(5):
        if not active.any():
            break
        c, *_ = np.linalg.lstsq(Xn[:, active], fx, rcond=None)
        coef[:] = 0
        coef[active] = c
        contrib = np.abs(coef) / (np.abs(coef).max() or 1.0)
        active = contrib > threshold
    share = coef**2 / (np.sum(coef**2) or 1.0)
    ranked = sorted(zip(names, share), key=lambda t: -t[1])
    return [(n, float(s)) for n, s in ranked if s > 0]
