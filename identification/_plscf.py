"""Poly-reference least-squares complex frequency-domain estimator (pLSCF, PolyMAX family).

Model (right matrix-fraction description, z-domain basis ``Omega_r(w) = exp(i w dt r)``
with ``dt = 1 / (2 fmax)``): for every output o the row H_o(w) (1 x n_in) is

    H_o(w) = N_o(w) D(w)^-1,   N_o = sum_r Omega_r beta_or,   D = sum_r Omega_r alpha_r

with real coefficient matrices (so poles come in conjugate pairs) and the
constraint ``alpha_p = I``.  The linearised equation error N_o - H_o D is
minimised; eliminating the numerator coefficients gives the reduced normal
equations ``M = sum_o (T_o - S_o^T R_o^-1 S_o)`` of size (p+1) n_in, which are
built once at the highest order and sliced for every lower order (the
basis is nested), so a whole stabilisation diagram costs one set of matrix
products plus one small solve and one companion eigenproblem per order.

The poles are ``s = ln(z) / dt`` with z the eigenvalues of the block companion
matrix of D; its eigenvectors carry the participation vectors (left null
vectors of D, one entry per reference).

Stability between consecutive orders (defaults after the usual PolyMAX charts):
frequency within ``tol_freq`` (1 %), damping within ``tol_damp`` (5 %, relative),
participation vector ``1 - MAC < tol_mac`` (0.02).  Status codes:
0 new pole, 1 stable frequency, 2 frequency + damping, 3 frequency + vector,
4 all three ("s").  Only physical poles are kept: Re s < 0, frequency inside
the band, 0 < zeta < ``zeta_max``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.linalg as sla

from rom import FRFData

from ._modal_tools import mac, modal_from_poles

STATUS_LABELS = ("new", "frequency", "frequency+damping", "frequency+vector", "stable")


class NoStablePoleError(ValueError):
    """The band holds no stable pole (or fewer than asked for)."""


@dataclass(frozen=True)
class StabilisationDiagram:
    """All physical poles of an order sweep, flat arrays of length N (one entry per pole)."""

    order: np.ndarray  # (N,) model order p of the pole (denominator degree)
    poles: np.ndarray  # (N,) continuous-time poles, rad/s, upper half plane
    freq_hz: np.ndarray  # (N,)
    zeta: np.ndarray  # (N,)
    participation: np.ndarray  # (N, n_in) unit-norm participation vectors
    status: np.ndarray  # (N,) 0..4, see STATUS_LABELS
    orders: np.ndarray  # orders computed
    fmin: float
    fmax: float
    tolerances: dict = field(default_factory=dict)
    frf_freq: np.ndarray | None = None  # for the plot underlay
    frf_sum: np.ndarray | None = None  # sum over FRFs of |H|

    @property
    def stable(self) -> np.ndarray:
        return self.status == 4

    def count(self) -> dict:
        return {lab: int(np.sum(self.status == k)) for k, lab in enumerate(STATUS_LABELS)}


def _output_weights(h: np.ndarray) -> np.ndarray:
    """One scalar per output: 1 / RMS of its FRFs, so every sensor counts alike."""
    rms = np.sqrt(np.mean(np.abs(h) ** 2, axis=(1, 2)))
    if np.any(rms == 0):
        bad = np.flatnonzero(rms == 0)
        raise ValueError(f"FRFs of output(s) {bad.tolist()} are identically zero in the band")
    return 1.0 / rms


def _reduced_normal_matrices(freq_hz, h, order_max, dt, weights):
    """T (m, m) summed over outputs and S (n_o, q, m), R (q, q) at the highest order."""
    n_o, n_i, _ = h.shape
    q = order_max + 1
    x = np.exp(1j * 2 * np.pi * freq_hz[:, None] * dt * np.arange(q)[None, :])  # (F, q)
    hw = h * weights[:, None, None]
    # Y_o[f, r*n_i + k] = -Omega_r(f) H_ok(f)
    y = -(x[None, :, :, None] * np.transpose(hw, (0, 2, 1))[:, :, None, :]).reshape(n_o, len(freq_hz), q * n_i)
    r = (x.conj().T @ x).real
    s = np.einsum("fa,ofb->oab", x.conj(), y).real
    yy = y.reshape(-1, q * n_i)
    t = (yy.conj().T @ yy).real
    return r, s, t


def _poles_at_order(r, s, t, p, n_i, dt):
    q, m = p + 1, (p + 1) * n_i
    rp = r[:q, :q]
    sp = s[:, :q, :m]
    try:
        cf = sla.cho_factor(rp)
        rinv_s = np.stack([sla.cho_solve(cf, so) for so in sp])
    except np.linalg.LinAlgError:
        rinv_s = np.linalg.solve(rp[None], sp)
    mm = t[:m, :m] - np.einsum("oab,oac->bc", sp, rinv_s)
    k = p * n_i
    try:
        alpha = -np.linalg.solve(mm[:k, :k], mm[:k, k:])  # (p n_i, n_i): alpha_0..alpha_{p-1} stacked
    except np.linalg.LinAlgError:
        alpha = -np.linalg.lstsq(mm[:k, :k], mm[:k, k:], rcond=None)[0]
    # block companion of the transposed polynomial sum z^r alpha_r^T: right eigenvectors
    # [w; z w; ...] with w^T D(z) = 0, i.e. the participation vectors.
    comp = np.zeros((k, k))
    if p > 1:
        comp[: k - n_i, n_i:] = np.eye(k - n_i)
    comp[k - n_i :, :] = -alpha.reshape(p, n_i, n_i).transpose(0, 2, 1).transpose(1, 0, 2).reshape(n_i, k)
    z, vec = np.linalg.eig(comp)
    with np.errstate(divide="ignore", invalid="ignore"):
        poles = np.log(z) / dt
    part = vec[:n_i, :]
    nrm = np.linalg.norm(part, axis=0)
    part = part / np.where(nrm > 0, nrm, 1.0)
    return poles, part.T


def _match(prev, cur):
    """For each current pole the index of the closest previous pole (frequency + vector distance)."""
    if prev is None or prev["poles"].size == 0 or cur["poles"].size == 0:
        return None
    df = np.abs(cur["freq"][:, None] - prev["freq"][None, :]) / cur["freq"][:, None]
    dv = 1 - mac(cur["part"].T, prev["part"].T)
    return np.argmin(df + dv, axis=1), df, dv


def stabilisation_diagram(
    frf: FRFData,
    fmin: float | None = None,
    fmax: float | None = None,
    order_max: int = 40,
    order_min: int = 1,
    tol_freq: float = 0.01,
    tol_damp: float = 0.05,
    tol_mac: float = 0.02,
    zeta_max: float = 0.2,
) -> StabilisationDiagram:
    """Run pLSCF for orders ``order_min..order_max`` in [fmin, fmax] Hz and classify every pole.

    ``order`` p is the degree of the matrix denominator; it yields p * n_in poles
    (half of them in the upper half plane), so for n modes in the band p must
    reach at least 2 n / n_in, and over-modelling by 2-4x is normal.
    """
    if not isinstance(frf, FRFData):
        raise TypeError(f"frf must be a rom.FRFData, got {type(frf).__name__}")
    fmin = float(frf.freq[0]) if fmin is None else float(fmin)
    fmax = float(frf.freq[-1]) if fmax is None else float(fmax)
    if not fmin < fmax:
        raise ValueError(f"fmin must be < fmax, got fmin={fmin} Hz, fmax={fmax} Hz")
    if int(order_max) != order_max or order_max < 1 or order_min < 1 or order_min > order_max:
        raise ValueError(f"need integers 1 <= order_min <= order_max, got order_min={order_min}, order_max={order_max}")
    order_max, order_min = int(order_max), int(order_min)
    band = frf.band(fmin, fmax)
    f = band.freq
    n_o, n_i, n_f = band.frf.shape
    n_par = (order_max + 1) * (1 + n_i)  # unknowns per output row, numerator + denominator
    if n_f * n_i < n_par:
        raise ValueError(
            f"band {fmin}..{fmax} Hz holds {n_f} lines, too few for order_max={order_max} with "
            f"{n_i} reference(s); lower order_max or widen the band"
        )
    dt = 1.0 / (2.0 * fmax)
    r, s, t = _reduced_normal_matrices(f, band.frf, order_max, dt, _output_weights(band.frf))

    rows = []
    prev = None
    orders = np.arange(order_min, order_max + 1)
    for p in orders:
        poles, part = _poles_at_order(r, s, t, int(p), n_i, dt)
        fr, ze = modal_from_poles(poles)
        keep = np.isfinite(poles) & (poles.imag > 0) & (poles.real < 0) & (fr >= fmin) & (fr <= fmax) & (ze < zeta_max)
        cur = {"poles": poles[keep], "freq": fr[keep], "zeta": ze[keep], "part": part[keep]}
        status = np.zeros(cur["poles"].size, dtype=int)
        m = _match(prev, cur)
        if m is not None:
            j, df, dv = m
            i = np.arange(j.size)
            f_ok = df[i, j] < tol_freq
            d_ok = np.abs(cur["zeta"] - prev["zeta"][j]) / cur["zeta"] < tol_damp
            v_ok = dv[i, j] < tol_mac
            status = np.where(f_ok, 1, 0)
            status = np.where(f_ok & d_ok, 2, status)
            status = np.where(f_ok & v_ok & ~d_ok, 3, status)
            status = np.where(f_ok & d_ok & v_ok, 4, status)
        rows.append((np.full(cur["poles"].size, p), cur["poles"], cur["freq"], cur["zeta"], cur["part"], status))
        prev = cur
    cat = [np.concatenate([row[k] for row in rows]) for k in range(6)]
    return StabilisationDiagram(
        order=cat[0], poles=cat[1], freq_hz=cat[2], zeta=cat[3],
        participation=cat[4].reshape(-1, n_i), status=cat[5], orders=orders, fmin=fmin, fmax=fmax,
        tolerances={"freq": tol_freq, "damp": tol_damp, "mac": tol_mac, "zeta_max": zeta_max},
        frf_freq=f, frf_sum=np.sum(np.abs(band.frf), axis=(0, 1)),
    )


def select_poles(
    diagram: StabilisationDiagram,
    n_modes: int | None = None,
    cluster_tol: float = 0.002,
    min_fraction: float = 0.25,
    min_size: int = 3,
) -> np.ndarray:
    """Automatic pole selection: indices into ``diagram`` of one pole per physical mode, by frequency.

    Rule:
      1. candidates are the fully stable poles (frequency, damping and
         participation vector; status 4);
      2. they are clustered (average linkage) with the distance
         ``|f_a - f_b| / max(f_a, f_b) + 0.1 (1 - MAC(l_a, l_b))``
         cut at ``cluster_tol`` (0.2 %: far below the 0.5 % of the closest
         landing-gear pair, far above the scatter of a stable pole);
      3. a cluster is a mode if it holds at least ``max(min_size, min_fraction
         x number of orders)`` poles (a physical pole re-appears at most orders,
         a noise pole does not); with ``n_modes`` the ``n_modes`` largest
         clusters are kept instead;
      4. each mode is represented by the pole of its cluster closest to the
         cluster's median frequency and damping, highest order on ties.

    Raises ``NoStablePoleError`` if no cluster qualifies.
    """
    from scipy.cluster.hierarchy import fcluster, linkage
    from scipy.spatial.distance import squareform

    idx = np.flatnonzero(diagram.stable)
    band = f"{diagram.fmin:g}..{diagram.fmax:g} Hz"
    if idx.size == 0:
        raise NoStablePoleError(
            f"no stable pole in {band} up to order {int(diagram.orders[-1])}: the band holds no "
            "identifiable mode (or raise order_max / widen the band)"
        )
    f = diagram.freq_hz[idx]
    if idx.size == 1:
        labels = np.array([1])
    else:
        df = np.abs(f[:, None] - f[None, :]) / np.maximum(f[:, None], f[None, :])
        dv = 1 - mac(diagram.participation[idx].T)
        dist = df + 0.1 * np.clip(dv, 0, 1)
        dist = 0.5 * (dist + dist.T)
        np.fill_diagonal(dist, 0.0)
        labels = fcluster(linkage(squareform(dist, checks=False), method="average"), cluster_tol, criterion="distance")
    clusters = [np.flatnonzero(labels == c) for c in np.unique(labels)]
    sizes = np.array([len(c) for c in clusters])
    if n_modes is not None:
        if int(n_modes) < 1:
            raise ValueError(f"n_modes must be a positive integer, got {n_modes}")
        order = np.argsort(-sizes, kind="stable")[: int(n_modes)]
        if len(order) < n_modes:
            raise NoStablePoleError(f"asked for {n_modes} modes, but {band} holds only {len(order)} stable pole clusters")
    else:
        need = max(min_size, int(np.ceil(min_fraction * len(diagram.orders))))
        order = np.flatnonzero(sizes >= need)
        if order.size == 0:
            raise NoStablePoleError(
                f"no stable pole cluster in {band} with at least {need} poles (largest has {sizes.max()}); "
                "no mode identified"
            )
    chosen = []
    for c in order:
        members = idx[clusters[c]]
        fm, zm = np.median(diagram.freq_hz[members]), np.median(diagram.zeta[members])
        d = np.abs(diagram.freq_hz[members] - fm) / fm + np.abs(diagram.zeta[members] - zm) / zm
        best = np.flatnonzero(d <= d.min() * (1 + 1e-9) + 1e-15)
        chosen.append(members[best[np.argmax(diagram.order[members[best]])]])
    chosen = np.array(chosen)
    return chosen[np.argsort(diagram.freq_hz[chosen])]


def select_poles_near(diagram: StabilisationDiagram, approx_hz, window: float = 0.02) -> np.ndarray:
    """Manual selection: for each approximate frequency the stable pole within +-``window`` (relative)
    at the highest order, nearest in frequency; falls back to frequency-stable poles (status >= 1).
    """
    approx = np.atleast_1d(np.asarray(approx_hz, dtype=float))
    if approx.ndim != 1 or approx.size == 0 or not np.all(np.isfinite(approx)):
        raise ValueError(f"approx_hz must be a non-empty list of finite frequencies in Hz, got {approx_hz!r}")
    out = []
    for fa in approx:
        near = np.abs(diagram.freq_hz - fa) <= window * fa
        for ok in (near & diagram.stable, near & (diagram.status >= 1)):
            cand = np.flatnonzero(ok)
            if cand.size:
                top = cand[diagram.order[cand] == diagram.order[cand].max()]
                out.append(top[np.argmin(np.abs(diagram.freq_hz[top] - fa))])
                break
        else:
            raise NoStablePoleError(f"no stable pole within {100 * window:g} % of {fa:g} Hz")
    if len(set(out)) != len(out):
        raise ValueError(f"approx_hz {approx.tolist()} pick the same pole twice; give distinct frequencies")
    return np.array(out)
