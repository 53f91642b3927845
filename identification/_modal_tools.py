"""Modal comparison and synthesis: MAC, FRFs from poles and residues, fit error.

Pole/residue convention used throughout ``identification``: for a pole
``lam_r = -zeta_r w_r + i w_r sqrt(1 - zeta_r^2)`` and residue matrix
``R_r`` (n_out, n_in) the receptance is

    H(w) = sum_r R_r / (i w - lam_r) + conj(R_r) / (i w - conj(lam_r))
           + LR / (i w)^2 + UR                     (lower / upper residuals)

and mobility / accelerance multiply everything by (i w)^1 / (i w)^2.  For real
(normal) mass-normalised modes ``R_r = phi_r phi_r^T / (2 i w_dr)`` with
``w_dr = w_r sqrt(1 - zeta_r^2)``.
"""

from __future__ import annotations

import numpy as np

from rom._frf import KINDS

_POWER = {"receptance": 0, "mobility": 1, "accelerance": 2}


def small_blas():
    """Context: one BLAS thread.  The estimators work on many small matrices, where
    OpenBLAS threads only add synchronisation (10x slower on a busy machine)."""
    from threadpoolctl import threadpool_limits

    return threadpool_limits(limits=1, user_api="blas")


def kind_power(kind: str) -> int:
    """Power k of (i w)^k that turns receptance into ``kind``."""
    if kind not in KINDS:
        raise ValueError(f"kind must be one of {KINDS}, got {kind!r}")
    return _POWER[kind]


def mac(phi_a, phi_b=None) -> np.ndarray:
    """Modal assurance criterion between the columns of ``phi_a`` (n, la) and ``phi_b`` (n, lb).

    MAC_jk = |a_j^H b_k|^2 / ((a_j^H a_j)(b_k^H b_k)); works for complex shapes.
    """
    a = np.asarray(phi_a)
    b = a if phi_b is None else np.asarray(phi_b)
    if a.ndim == 1:
        a = a[:, None]
    if b.ndim == 1:
        b = b[:, None]
    if a.ndim != 2 or b.ndim != 2 or a.shape[0] != b.shape[0]:
        raise ValueError(f"mode sets must be (n_dof, n_modes) with equal n_dof, got {a.shape} and {b.shape}")
    num = np.abs(a.conj().T @ b) ** 2
    den = np.outer(np.sum(np.abs(a) ** 2, axis=0), np.sum(np.abs(b) ** 2, axis=0))
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(den > 0, num / den, 0.0)


def poles_from_modal(freq_hz, zeta) -> np.ndarray:
    """Continuous-time poles lam = -zeta w + i w sqrt(1 - zeta^2) (upper half plane)."""
    w = 2 * np.pi * np.asarray(freq_hz, dtype=float)
    z = np.asarray(zeta, dtype=float)
    return -z * w + 1j * w * np.sqrt(1 - z**2)


def modal_from_poles(poles):
    """(natural frequency Hz, damping ratio) of continuous-time poles."""
    poles = np.asarray(poles)
    wn = np.abs(poles)
    with np.errstate(divide="ignore", invalid="ignore"):
        zeta = -np.real(poles) / wn
    return wn / (2 * np.pi), zeta


def residues_from_real_modes(phi_out, phi_in, freq_hz, zeta) -> np.ndarray:
    """Residues R (n_modes, n_out, n_in) of mass-normalised real modes (see module doc)."""
    lam = poles_from_modal(freq_hz, zeta)
    phi_out = np.asarray(phi_out, dtype=float)
    phi_in = np.asarray(phi_in, dtype=float)
    return np.einsum("or,ir->roi", phi_out, phi_in) / (2j * np.imag(lam))[:, None, None]


def synthesize_frf(freq_hz, poles, residues, kind="receptance", lower=None, upper=None) -> np.ndarray:
    """FRF matrix (n_out, n_in, n_freq) from poles (l,) and residues (l, n_out, n_in).

    ``lower``/``upper`` are the residual matrices LR, UR (n_out, n_in) of the
    receptance model (see module doc; ``upper`` may be (n_terms, n_out, n_in),
    term k multiplying (i w)^(2k)); ``kind`` multiplies by (i w)^k.
    """
    iw = 2j * np.pi * np.asarray(freq_hz, dtype=float)
    poles = np.asarray(poles, dtype=complex)
    res = np.asarray(residues, dtype=complex)
    if res.ndim != 3 or res.shape[0] != poles.size:
        raise ValueError(f"residues must have shape (n_modes={poles.size}, n_out, n_in), got {res.shape}")
    basis = 1.0 / (iw[None, :] - poles[:, None])  # (l, F)
    basis_c = 1.0 / (iw[None, :] - poles.conj()[:, None])
    h = np.einsum("roi,rf->oif", res, basis) + np.einsum("roi,rf->oif", res.conj(), basis_c)
    with np.errstate(divide="ignore", invalid="ignore"):
        if lower is not None:
            h = h + np.asarray(lower)[..., None] / iw**2
    if upper is not None:
        up = np.asarray(upper)
        up = up[None] if up.ndim == 2 else up
        for k in range(up.shape[0]):
            h = h + up[k][..., None] * iw ** (2 * k)
    return h * iw ** kind_power(kind)


def frf_error(measured, synthesized) -> float:
    """Relative fit error ||H_meas - H_syn||_F / ||H_meas||_F over all FRFs and lines (fraction)."""
    m = np.asarray(measured)
    s = np.asarray(synthesized)
    if m.shape != s.shape:
        raise ValueError(f"measured and synthesized FRFs differ in shape: {m.shape} vs {s.shape}")
    return float(np.linalg.norm(m - s) / np.linalg.norm(m))


def frf_correlation(measured, synthesized) -> np.ndarray:
    """Frequency-response assurance criterion per FRF (n_out, n_in): |m^H s|^2 / (|m|^2 |s|^2)."""
    m = np.asarray(measured)
    s = np.asarray(synthesized)
    num = np.abs(np.sum(m.conj() * s, axis=-1)) ** 2
    den = np.sum(np.abs(m) ** 2, axis=-1) * np.sum(np.abs(s) ** 2, axis=-1)
    return num / den


def modal_phase_collinearity(psi) -> np.ndarray:
    """MPC of complex shapes (n_dof, l): 1 for a real (normal) mode, -> 0 for a fully complex one.

    MPC = ((Sxx - Syy)^2 + 4 Sxy^2) / (Sxx + Syy)^2 with x, y the real and
    imaginary parts (Pappa's definition, independent of the shape's phase).
    """
    psi = np.asarray(psi, dtype=complex)
    if psi.ndim == 1:
        psi = psi[:, None]
    x, y = np.real(psi), np.imag(psi)
    sxx = np.sum(x * x, 0)
    syy = np.sum(y * y, 0)
    sxy = np.sum(x * y, 0)
    return ((sxx - syy) ** 2 + 4 * sxy**2) / (sxx + syy) ** 2


def real_modes(psi) -> np.ndarray:
    """Real (normal) shapes from complex ones: rotate each column so the norm of its real part is largest.

    The angle t maximising ||Re(e^{i t} psi)|| solves tan 2t = -2 Sxy / (Sxx - Syy);
    the result keeps the magnitude scale (for a real mode times e^{i a} it is
    exact).  Sign: the largest component is made positive.
    """
    psi = np.asarray(psi, dtype=complex)
    single = psi.ndim == 1
    if single:
        psi = psi[:, None]
    x, y = np.real(psi), np.imag(psi)
    sxx = np.sum(x * x, 0)
    syy = np.sum(y * y, 0)
    sxy = np.sum(x * y, 0)
    theta = 0.5 * np.arctan2(-2 * sxy, sxx - syy)
    out = (psi * np.exp(1j * theta)[None, :]).real
    k = np.argmax(np.abs(out), axis=0)
    out = out * np.sign(out[k, np.arange(out.shape[1])])[None, :]
    return out[:, 0] if single else out
