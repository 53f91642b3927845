"""Least-squares frequency-domain (LSFD) residues and mode shapes for known poles.

With the poles fixed, every FRF H_oi is linear in its residues (complex, one per
pole), a real lower residual LR (the inertia of modes below the band; receptance
term LR / (i w)^2) and a real upper residual (flexibility of modes above the
band; receptance UR_0 + UR_1 (i w)^2 + ..., the Taylor series of those modes;
the second term matters when a mode sits just above fmax), see :mod:`identification._modal_tools`.  All FRFs share
one design matrix, so one real least-squares solve gives every residue.

Mode shapes: the scaled residue ``A_r = 2 i w_dr R_r`` equals ``phi_r phi_r^T``
(outputs x references) for a mass-normalised real mode, because the receptance
of the real-mode model is

    H_oi(w) = sum_r phi_or phi_ir / (w_r^2 - w^2 + 2 i zeta_r w_r w)

and 1 / (w_r^2 - w^2 + 2 i zeta_r w_r w) = [1/(i w - lam) - 1/(i w - conj(lam))] / (2 i w_dr).
A_r is reduced to rank one, ``A_r ~ psi_r l_r^T`` (SVD), and where a reference is
also measured as a response (a driving point, same DOF name) reciprocity
``l_r = c_r psi_r[driving rows]`` fixes the scale: the mass-normalised complex
shape is ``sqrt(c_r) psi_r`` (c_r by least squares over all driving points).
Without a driving point the shapes are only unit-normalised (largest entry 1).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rom import FRFData

from ._modal_tools import kind_power, small_blas, synthesize_frf


@dataclass(frozen=True)
class LSFDResult:
    residues: np.ndarray  # (l, n_out, n_in) complex, receptance convention
    lower: np.ndarray | None  # (n_out, n_in) real, receptance LR
    upper: np.ndarray | None  # (n_terms, n_out, n_in) real, receptance UR_k of (i w)^(2k)
    shapes: np.ndarray  # (n_out, l) complex; mass-normalised if mass_normalised
    participation: np.ndarray  # (l, n_in) complex, l_r of A_r ~ psi_r l_r^T
    mass_normalised: bool
    driving_points: tuple[tuple[int, int], ...]  # (output index, input index)
    rank_one_error: np.ndarray  # (l,) ||A_r - psi l^T|| / ||A_r||: how well one shape explains A_r


def _n_upper(upper_residual) -> int:
    n = int(upper_residual)  # True -> 1 term, or an explicit number of terms
    if n < 0 or n > 3:
        raise ValueError(f"upper_residual must be a bool or a number of terms 0..3, got {upper_residual!r}")
    return n


def _design(freq_hz, poles, kind, lower_residual, upper_residual):
    """Complex basis columns (F, l) for the residues of ``poles`` and the residual columns (F, n_res)."""
    iw = 2j * np.pi * np.asarray(freq_hz)
    k = kind_power(kind)
    b = 1 / (iw[:, None] - poles[None, :])
    c = 1 / (iw[:, None] - poles.conj()[None, :])
    res_cols = []
    if lower_residual:
        res_cols.append(1 / iw**2)
    for term in range(_n_upper(upper_residual)):
        res_cols.append(iw ** (2 * term))  # Taylor series of the modes above the band: UR_0 + UR_1 (i w)^2 + ...
    res = (np.stack(res_cols, axis=1) if res_cols else np.zeros((iw.size, 0))) * (iw**k)[:, None]
    return b * (iw**k)[:, None], c * (iw**k)[:, None], res


def _solve_real(a, rhs):
    """Real least squares for complex equations a x = rhs, x real (column-scaled for conditioning)."""
    ar = np.concatenate([a.real, a.imag])
    scale = np.linalg.norm(ar, axis=0)
    scale = np.where(scale > 0, scale, 1.0)
    rr = np.concatenate([rhs.real, rhs.imag])
    with small_blas():
        return np.linalg.lstsq(ar / scale, rr, rcond=None)[0] / scale[:, None]


def lsfd(frf: FRFData, poles, fmin=None, fmax=None, lower_residual=True, upper_residual=3,
         participation=None) -> LSFDResult:
    """Residues, residuals and mode shapes for the upper-half-plane ``poles`` (rad/s) in [fmin, fmax].

    With ``participation`` (l, n_in) (the pLSCF participation vectors) the
    residues are constrained to ``R_r = psi_r l_r^T`` (poly-reference LSFD: only
    the shapes are unknown, which keeps closely spaced modes apart); without it
    every FRF gets free complex residues that are split by SVD afterwards.
    On the synthetic landing-gear truth the constrained form keeps MAC > 0.994
    for the 433.5/435.6 Hz pair in every FRF kind (free residues: 0.96-0.999).
    """
    poles = np.atleast_1d(np.asarray(poles, dtype=complex))
    if poles.ndim != 1 or poles.size == 0:
        raise ValueError("poles must be a non-empty 1-D array of continuous-time poles (rad/s)")
    if np.any(np.imag(poles) <= 0) or not np.all(np.isfinite(poles)):
        raise ValueError("poles must be finite with positive imaginary part (one per mode)")
    band = frf.band(fmin, fmax)
    if band.freq[0] <= 0:
        raise ValueError("the LSFD band must start above 0 Hz (the residual terms are singular at DC); raise fmin")
    n_o, n_i, n_f = band.frf.shape
    l = poles.size
    b, c, res = _design(band.freq, poles, band.kind, lower_residual, upper_residual)
    n_res = res.shape[1]
    if participation is None:
        a = np.concatenate([b + c, 1j * (b - c), res], axis=1)  # Re R, Im R, residuals
        if 2 * n_f < a.shape[1]:
            raise ValueError(f"{n_f} frequency lines are too few for {l} poles and the residual terms")
        x = _solve_real(a, band.frf.reshape(n_o * n_i, n_f).T)
        residues = (x[:l] + 1j * x[l : 2 * l]).reshape(l, n_o, n_i)
        resid = x[2 * l :].reshape(n_res, n_o, n_i)
    else:
        lp = np.asarray(participation, dtype=complex)
        if lp.shape != (l, n_i):
            raise ValueError(f"participation must have shape (n_modes={l}, n_in={n_i}), got {lp.shape}")
        # rows: (input i, line f); unknowns: Re psi_r, Im psi_r, then residuals per input
        bl = b[None, :, :] * lp.T[:, None, :]  # (n_i, F, l)
        cl = c[None, :, :] * lp.conj().T[:, None, :]
        blocks = [bl + cl, 1j * (bl - cl)]
        eye = np.eye(n_i)[:, None, :, None] * res[None, :, None, :]  # (n_i, F, n_i, n_res)
        a = np.concatenate(blocks + [eye.reshape(n_i, n_f, n_i * n_res)], axis=2).reshape(n_i * n_f, -1)
        rhs = np.transpose(band.frf, (1, 2, 0)).reshape(n_i * n_f, n_o)
        x = _solve_real(a, rhs)
        psi = (x[:l] + 1j * x[l : 2 * l]).T  # (n_o, l)
        residues = np.einsum("or,ri->roi", psi, lp)
        resid = x[2 * l :].reshape(n_i, n_res, n_o).transpose(1, 2, 0)
    pos = 0
    lower = upper = None
    if lower_residual:
        lower = resid[pos]
        pos += 1
    if _n_upper(upper_residual):
        upper = resid[pos:]
    shapes, part, massn, drive, r1 = shapes_from_residues(residues, poles, band.outputs, band.inputs)
    return LSFDResult(residues, lower, upper, shapes, part, massn, drive, r1)


def shapes_from_residues(residues, poles, outputs, inputs):
    """Rank-one split of the scaled residues and driving-point mass normalisation (module doc)."""
    residues = np.asarray(residues, dtype=complex)
    l, n_o, n_i = residues.shape
    scaled = 2j * np.imag(np.asarray(poles))[:, None, None] * residues  # A_r = phi phi_ref^T for real modes
    u, s, vh = np.linalg.svd(scaled)
    psi = u[:, :, 0]  # (l, n_o)
    part = s[:, :1] * vh[:, 0, :]  # (l, n_i): A_r ~ psi_r part_r^T
    approx = psi[:, :, None] * part[:, None, :]
    r1 = np.linalg.norm(scaled - approx, axis=(1, 2)) / np.linalg.norm(scaled, axis=(1, 2))
    drive = tuple((outputs.index(name), j) for j, name in enumerate(inputs) if name in outputs)
    if drive:
        o_idx = np.array([d[0] for d in drive])
        i_idx = np.array([d[1] for d in drive])
        num = np.sum(part[:, i_idx] * psi[:, o_idx].conj(), axis=1)
        den = np.sum(np.abs(psi[:, o_idx]) ** 2, axis=1)
        if np.any(den <= 1e-12 * np.max(np.abs(psi) ** 2, axis=1)):
            bad = np.flatnonzero(den <= 1e-12 * np.max(np.abs(psi) ** 2, axis=1)).tolist()
            raise ValueError(f"mode(s) {bad} have a node at every driving point; cannot mass-normalise")
        shapes = psi * np.sqrt(num / den)[:, None]
    else:
        k = np.argmax(np.abs(psi), axis=1)
        shapes = psi / psi[np.arange(l), k][:, None]
    return shapes.T, part, bool(drive), drive, r1


def modal_residues(shapes, poles, inputs_idx):
    """Residues (l, n_out, n_in) of complex mass-normalised shapes: R = psi psi_ref^T / (2 i w_d)."""
    shapes = np.asarray(shapes, dtype=complex)
    ref = shapes[list(inputs_idx), :]
    return np.einsum("or,ir->roi", shapes, ref) / (2j * np.imag(np.asarray(poles)))[:, None, None]


def synthesize(frf: FRFData, poles, result: LSFDResult) -> FRFData:
    """The LSFD model evaluated on ``frf``'s axis (same kind)."""
    h = synthesize_frf(frf.freq, poles, result.residues, frf.kind, result.lower, result.upper)
    return FRFData(frf.freq, h, frf.outputs, frf.inputs, frf.kind)
