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

from ._modal_tools import mac, modal_from_poles, small_blas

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


WEIGHTINGS = ("uniform", "relative")


def _output_weights(h: np.ndarray, weighting: str) -> np.ndarray:
    """(n_o, F) equation-error weights.

    ``uniform``: one scalar per output, 1 / RMS of its FRFs (every sensor counts
    alike, lines weighted by their magnitude as in plain LSCF);
    ``relative``: 1 / |H_o(f)| per line (relative error, the right choice for
    noise proportional to the FRF magnitude).
    """
    if weighting not in WEIGHTINGS:
        raise ValueError(f"weighting must be one of {WEIGHTINGS}, got {weighting!r}")
    rms = np.sqrt(np.mean(np.abs(h) ** 2, axis=(1, 2)))
    if np.any(rms == 0):
        bad = np.flatnonzero(rms == 0)
        raise ValueError(f"FRFs of output(s) {bad.tolist()} are identically zero in the band")
    if weighting == "uniform":
        return np.repeat((1.0 / rms)[:, None], h.shape[2], axis=1)
    mag = np.sqrt(np.mean(np.abs(h) ** 2, axis=1))
    return 1.0 / np.maximum(mag, 1e-12 * rms[:, None])


def _toeplitz_blocks(c, q):
    """Real block matrix M[(a,k),(r,l)] = Re c[r - a, k, l] from c over lags -(q-1)..q-1 (index lag + q - 1)."""
    lag = np.arange(q)[None, :] - np.arange(q)[:, None] + q - 1  # (a, r)
    blocks = c[lag].real  # (q, q, n_k, n_l)
    return blocks.transpose(0, 2, 1, 3).reshape(q * c.shape[1], q * c.shape[2])


def _reduced_normal_matrices(freq_hz, h, order_max, dt, weights):
    """R^-1/2-whitened S (n_o, q, m) and T (m, m) at the highest order (q = p+1, m = q n_i).

    ``weights`` (n_o, F) weight the equation error of output o at every line.
    With the z-domain basis every normal-equation block is Toeplitz (it depends
    on the lag r - a only), so all of them come from sums over lines of
    w^2 exp(i w dt lag) times 1 (R_o), H (S_o) or H^H H (T).  The Cholesky factor
    of R_o is nested: the factor of a leading block is the leading block of the
    factor, and so is its inverse.  Hence ``Z_o = L_o^-1 S_o`` computed once at
    the highest order gives every lower order by slicing.
    """
    n_o, n_i, n_f = h.shape
    q = order_max + 1
    lags = np.arange(-(q - 1), q)
    e = np.exp(1j * 2 * np.pi * dt * lags[:, None] * freq_hz[None, :])  # (2q-1, F)
    w2 = weights**2
    hw = h * w2[:, None, :]
    cr = e @ w2.T  # (2q-1, n_o)
    # S_o[a, (r,k)] = -Re sum_f w^2 e^{i w dt (r-a)} H_ok(f)
    g = (e @ hw.reshape(n_o * n_i, n_f).T).reshape(2 * q - 1, n_o, n_i)
    # T[(a,k),(r,l)] = Re sum_o sum_f w^2 e^{i w dt (r-a)} conj(H_ok) H_ol
    hh = np.einsum("okf,olf,of->fkl", h.conj(), h, w2).reshape(n_f, n_i * n_i)
    t = _toeplitz_blocks((e @ hh).reshape(2 * q - 1, n_i, n_i), q)
    z = np.empty((n_o, q, q * n_i))
    for o in range(n_o):
        ro = _toeplitz_blocks(cr[:, o, None, None], q)
        try:
            chol = np.linalg.cholesky(ro)
        except np.linalg.LinAlgError:
            # a narrow band far from 0 Hz covers a short arc of the unit circle, where the
            # basis is nearly collinear; a tiny ridge keeps the whitening finite
            chol = np.linalg.cholesky(ro + 1e-10 * np.trace(ro) / q * np.eye(q))
        z[o] = sla.solve_triangular(chol, -_toeplitz_blocks(g[:, o, None, :], q), lower=True)
    return z, t


def _poles_at_order(mm, p, n_i, dt, keep):
    """Poles and participation vectors from the reduced normal matrix ``mm`` ((p+1) n_i square).

    ``keep(poles) -> mask`` picks the physical poles; participation vectors are
    computed for those only (null vector of D(z)^T, cheaper than eigenvectors).
    """
    k = p * n_i
    try:
        alpha = -np.linalg.solve(mm[:k, :k], mm[:k, k:])  # (p n_i, n_i): alpha_0..alpha_{p-1} stacked
    except np.linalg.LinAlgError:
        alpha = -np.linalg.lstsq(mm[:k, :k], mm[:k, k:], rcond=None)[0]
    blocks = alpha.reshape(p, n_i, n_i)
    comp = np.zeros((k, k))
    if p > 1:
        comp[: k - n_i, n_i:] = np.eye(k - n_i)
    comp[k - n_i :, :] = -blocks.transpose(1, 0, 2).reshape(n_i, k)  # companion of sum z^r alpha_r
    z = np.linalg.eigvals(comp)
    with np.errstate(divide="ignore", invalid="ignore"):
        poles = np.log(z) / dt
    mask = keep(poles)
    zk = z[mask]
    # D(z)^T w = 0 (w^T D = 0): the participation vector of the pole
    coef = np.concatenate([blocks, np.eye(n_i)[None]], axis=0)  # alpha_0..alpha_p
    d = np.einsum("nr,rij->nji", zk[:, None] ** np.arange(p + 1)[None, :], coef)
    part = np.linalg.svd(d)[2][:, -1, :].conj() if zk.size else np.zeros((0, n_i), complex)
    return poles[mask], part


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
    weighting: str = "uniform",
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
    n_o, n_i, n_f = band.frf.shape
    n_par = (order_max + 1) * (1 + n_i)  # unknowns per output row, numerator + denominator
    if n_f * n_i < n_par:
        raise ValueError(
            f"band {fmin}..{fmax} Hz holds {n_f} lines, too few for order_max={order_max} with "
            f"{n_i} reference(s); lower order_max or widen the band"
        )
    with small_blas():
        return _sweep(band, fmin, fmax, order_min, order_max, tol_freq, tol_damp, tol_mac, zeta_max, weighting)


def _sweep(band, fmin, fmax, order_min, order_max, tol_freq, tol_damp, tol_mac, zeta_max, weighting):
    f = band.freq
    n_o, n_i, n_f = band.frf.shape
    dt = 1.0 / (2.0 * fmax)
    z, t = _reduced_normal_matrices(f, band.frf, order_max, dt, _output_weights(band.frf, weighting))
    gram = np.zeros_like(t)

    def keep(poles):
        fr, ze = modal_from_poles(poles)
        with np.errstate(invalid="ignore"):
            return (np.isfinite(poles) & (poles.imag > 0) & (poles.real < 0) & (fr >= fmin) & (fr <= fmax)
                    & (ze < zeta_max))  # sum_o Z_o[:q]^T Z_o[:q], grown one basis row at a time

    rows = []
    prev = None
    orders = np.arange(order_min, order_max + 1)
    q_done = 0
    for p in orders:
        q, m = int(p) + 1, (int(p) + 1) * n_i
        for row in range(q_done, q):
            zr = z[:, row, :]
            gram += zr.T @ zr
        q_done = q
        poles, part = _poles_at_order(t[:m, :m] - gram[:m, :m], int(p), n_i, dt, keep)
        fr, ze = modal_from_poles(poles)
        cur = {"poles": poles, "freq": fr, "zeta": ze, "part": part}
        status = np.zeros(cur["poles"].size, dtype=int)
        m = _match(prev, cur)
        if m is not None:
            assert prev is not None  # _match finds none without a previous order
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
    min_fraction: float = 0.5,
    min_size: int = 3,
    from_order: int | None = None,
) -> np.ndarray:
    """Automatic pole selection: indices into ``diagram`` of one pole per physical mode, by frequency.

    Rule:
      1. candidates are the fully stable poles (frequency, damping and
         participation vector; status 4) of the upper half of the order sweep
         (orders >= ``from_order``, default the middle order): low orders
         under-model closely spaced modes and show one merged pole for them;
      2. they are clustered (average linkage) with the distance
         ``|f_a - f_b| / max(f_a, f_b) + 0.1 (1 - MAC(l_a, l_b))``
         cut at ``cluster_tol`` (0.2 %: far below the 0.5 % of the closest
         landing-gear pair, far above the scatter of a stable pole);
      3. a cluster is a mode if it holds at least ``max(min_size, min_fraction
         x number of candidate orders)`` poles (a physical pole re-appears at most orders,
         a noise pole does not); with ``n_modes`` the ``n_modes`` largest
         clusters are kept instead;
      4. each mode is represented by the pole of its cluster closest to the
         cluster's median frequency and damping, highest order on ties.

    Raises ``NoStablePoleError`` if no cluster qualifies.
    """
    from scipy.cluster.hierarchy import fcluster, linkage
    from scipy.spatial.distance import squareform

    orders = diagram.orders
    if from_order is None:
        from_order = int(orders[0] + (orders[-1] - orders[0]) // 2)
    n_cand_orders = int(np.sum(orders >= from_order))
    idx = np.flatnonzero(diagram.stable & (diagram.order >= from_order))
    band = f"{diagram.fmin:g}..{diagram.fmax:g} Hz"
    if idx.size == 0:
        raise NoStablePoleError(
            f"no stable pole in {band} at orders {from_order}..{int(orders[-1])}: the band holds no "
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
            raise NoStablePoleError(
                f"asked for {n_modes} modes, but {band} holds only {len(order)} stable pole clusters"
            )
    else:
        need = max(min_size, int(np.ceil(min_fraction * n_cand_orders)))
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
    at the highest order, nearest in frequency (poles stable in fewer tests are not offered:
    noise poles pass one or two tests by chance).
    """
    approx = np.atleast_1d(np.asarray(approx_hz, dtype=float))
    if approx.ndim != 1 or approx.size == 0 or not np.all(np.isfinite(approx)):
        raise ValueError(f"approx_hz must be a non-empty list of finite frequencies in Hz, got {approx_hz!r}")
    out = []
    for fa in approx:
        near = np.abs(diagram.freq_hz - fa) <= window * fa
        cand = np.flatnonzero(near & diagram.stable)
        if cand.size == 0:
            raise NoStablePoleError(f"no stable pole within {100 * window:g} % of {fa:g} Hz")
        top = cand[diagram.order[cand] == diagram.order[cand].max()]
        out.append(top[np.argmin(np.abs(diagram.freq_hz[top] - fa))])
    if len(set(out)) != len(out):
        raise ValueError(f"approx_hz {approx.tolist()} pick the same pole twice; give distinct frequencies")
    return np.array(out)
