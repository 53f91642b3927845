"""Aeroelastic stability of a cantilever wing: divergence and flutter speeds by the p-k method.

Structure.  A set of ``n`` mass-normalised structural modes sampled at spanwise
aerodynamic stations (:class:`AeroelasticModes`): natural frequencies, the
upward displacement of the elastic axis (plunge) and the nose-up twist of each
mode at each station, the station weights (strip widths or quadrature weights),
the chord, the elastic-axis position and the section lift slope.  Inertial
coupling (a centre of mass off the elastic axis) lives in the modes themselves.

Aerodynamics.  Theodorsen's unsteady thin-airfoil theory on every strip (strip
theory, no spanwise induction), Bisplinghoff-Ashley-Halfman / Hodges & Pierce
form, with h positive down, alpha nose up, b = c/2, a = elastic-axis position
aft of mid-chord in semi-chords:

    L   = pi rho b^2 (h'' + V a' - b a a'') + 2 pi rho V b C(k) [h' + V alpha + b (1/2 - a) alpha']
    M_a = pi rho b^2 (b a h'' - V b (1/2 - a) alpha' - b^2 (1/8 + a^2) alpha'')
          + 2 pi rho V b^2 (a + 1/2) C(k) [h' + V alpha + b (1/2 - a) alpha']

C(k) = H1(k) / (H1(k) + i H0(k)) with Hankel functions of the second kind
(``scipy.special.hankel2``), k = omega b / V.  The circulatory terms are scaled
by lift_slope / (2 pi) (a section lift slope other than thin-airfoil theory's).
For harmonic motion at frequency omega the strip loads projected on the modes
give a complex generalised aerodynamic matrix Q(omega, V): F = Q eta.

p-k method (Hassig 1971).  For each speed and mode, with eta ~ exp(p t):

    p^2 eta + p (2 zeta Omega - Im Q / omega) eta + (Omega^2 - Re Q) eta = 0,

Q evaluated at omega = Im p, iterated until the frequency is consistent
(relative change < tol).  The damping is reported as g = 2 Re p / Im p (the
structural damping the mode would need to be neutral); at g = 0 the p-k
solution is the exact harmonic (Theodorsen) flutter solution.  The flutter
speed is the lowest speed where a mode's g crosses zero from below, refined by
Brent's method on g(V).  Branches are followed from speed to speed by a one-to-one
MAC assignment of eigenvectors.  A heavily damped branch can lose its oscillatory
fixed point (Im p(omega) < omega for every omega: the light composite wing's
bending branch above ~70 m/s); it is then represented by the real root at
k ~ 0 most like it (``oscillatory`` False, g undefined), and an iteration that
finds neither is reported as not converged.

Divergence.  The static (k = 0, C = 1) aerodynamic stiffness is V^2 K_a; the
divergence speed is the lowest V with det(Omega^2 - V^2 K_a) = 0, i.e.
V_D^2 = 1 / (largest positive real eigenvalue of Omega^-2 K_a).

Reference cases built here: :func:`goland_wing` (the classic Goland 1945
cantilever, modes by Rayleigh-Ritz from uncoupled cantilever bending and
torsion shapes, :func:`uniform_wing_modes`) and :func:`typical_section` (a
two-degree-of-freedom section on springs, whose divergence has a closed form).
"""

from __future__ import annotations

import math
from typing import NamedTuple, cast

import equinox as eqx
import numpy as np
from jaxtyping import ArrayLike, Float

from ._wing_standin import cantilever_bending_shape

RHO_SEA_LEVEL = 1.225  # kg/m^3, ISA


class AeroelasticModes(eqx.Module):
    """Structural modes at spanwise aerodynamic stations (numpy arrays, SI units).

    ``omega`` (n,) rad/s; ``plunge`` (s, n) upward elastic-axis displacement per unit modal coordinate (m);
    ``twist`` (s, n) nose-up twist (rad); modes mass-normalised (modal mass 1). ``y`` (s,) station positions,
    ``width`` (s,) the span each station stands for (strip widths or quadrature weights, m);
    ``chord`` (s,) m; ``elastic_axis`` (s,) fraction of chord from the leading edge; ``lift_slope`` (s,) per
    rad; ``zeta`` (n,) structural modal damping ratios. ``meta``: where the modes come from.
    """

    omega: Float[np.ndarray, " n"]
    plunge: Float[np.ndarray, "s n"]
    twist: Float[np.ndarray, "s n"]
    y: Float[np.ndarray, " s"]
    width: Float[np.ndarray, " s"]
    chord: Float[np.ndarray, " s"]
    elastic_axis: Float[np.ndarray, " s"]
    lift_slope: Float[np.ndarray, " s"]
    zeta: Float[np.ndarray, " n"]
    meta: dict = eqx.field(static=True)

    def __init__(self, omega, plunge, twist, y, width, chord, elastic_axis, lift_slope: ArrayLike = 2 * np.pi,
                 zeta: ArrayLike = 0.0, meta=None):
        omega = np.atleast_1d(np.asarray(omega, float))
        n = omega.size
        plunge, twist = np.asarray(plunge, float), np.asarray(twist, float)
        y = np.atleast_1d(np.asarray(y, float))
        s = y.size
        for name, arr in (("plunge", plunge), ("twist", twist)):
            if arr.shape != (s, n):
                raise ValueError(f"{name} must have shape (stations, modes) = ({s}, {n}), got {arr.shape}")
        self.omega, self.plunge, self.twist, self.y = omega, plunge, twist, y

        def per_station(name, v):
            v = np.broadcast_to(np.asarray(v, float), (s,)).copy() if np.ndim(v) == 0 else np.asarray(v, float)
            if v.shape != (s,):
                raise ValueError(f"{name} must be a scalar or have shape ({s},) (one per station), got {v.shape}")
            return v

        self.width = per_station("width", width)
        self.chord = per_station("chord", chord)
        self.elastic_axis = per_station("elastic_axis", elastic_axis)
        self.lift_slope = per_station("lift_slope", lift_slope)
        self.zeta = np.broadcast_to(np.asarray(zeta, float), (n,)).copy()
        self.meta = {} if meta is None else dict(meta)
        if not (np.all(np.isfinite(omega)) and np.all(omega > 0)):
            raise ValueError(f"omega must be finite and positive (rad/s), got {omega}")
        if np.any(self.chord <= 0) or np.any(self.width <= 0):
            raise ValueError("chord and width must be positive at every station")
        if not (np.all(np.isfinite(plunge)) and np.all(np.isfinite(twist))):
            raise ValueError("plunge and twist must be finite")

    @property
    def n_modes(self) -> int:
        return self.omega.size

    @property
    def semi_chord(self):
        return 0.5 * self.chord

    @property
    def a(self):
        """Elastic-axis position aft of mid-chord, in semi-chords (Theodorsen's a)."""
        return 2.0 * self.elastic_axis - 1.0

    def with_meta(self, **extra) -> AeroelasticModes:
        return AeroelasticModes(self.omega, self.plunge, self.twist, self.y, self.width, self.chord,
                                self.elastic_axis, self.lift_slope, self.zeta, dict(self.meta, **extra))

    def select(self, modes) -> AeroelasticModes:
        """The modes with indices ``modes`` (same stations)."""
        idx = np.asarray(modes, int)
        return AeroelasticModes(self.omega[idx], self.plunge[:, idx], self.twist[:, idx], self.y, self.width,
                                self.chord, self.elastic_axis, self.lift_slope, self.zeta[idx], self.meta)


# --- aerodynamics -----------------------------------------------------------------
def theodorsen(k):
    """Theodorsen's function C(k) = H1(k) / (H1(k) + i H0(k)) (Hankel functions of the second kind); C(0) = 1."""
    from scipy.special import hankel2

    k = np.asarray(k, float)
    if np.any(k < 0):
        raise ValueError("reduced frequency k must be >= 0")
    safe = np.where(k > 0, k, 1.0)
    h1, h0 = hankel2(1, safe), hankel2(0, safe)
    return np.where(k > 0, h1 / (h1 + 1j * h0), 1.0 + 0.0j)


def _strip_matrices(modes: AeroelasticModes, rho: float, speed: float, omega: float):
    """Per-strip 2x2 complex load matrices [L_up; M] = A [z_up; alpha] for harmonic motion (s, 2, 2)."""
    b, a = modes.semi_chord, modes.a
    scale = modes.lift_slope / (2.0 * np.pi)
    iw = 1j * omega
    # C(k) once per distinct semi-chord (a uniform wing has one)
    chords, where = np.unique(b, return_inverse=True)
    c = theodorsen(omega * chords / speed)[where] * scale
    # Theodorsen with h positive down: L = Lh h + La alpha, M = Mh h + Ma alpha
    lh = np.pi * rho * b**2 * (iw**2) + 2 * np.pi * rho * speed * b * c * iw
    la = (np.pi * rho * b**2 * (speed * iw - b * a * iw**2)
          + 2 * np.pi * rho * speed * b * c * (speed + b * (0.5 - a) * iw))
    mh = np.pi * rho * b**2 * (b * a * iw**2) + 2 * np.pi * rho * speed * b**2 * (a + 0.5) * c * iw
    ma = (np.pi * rho * b**2 * (-speed * b * (0.5 - a) * iw - b**2 * (0.125 + a**2) * iw**2)
          + 2 * np.pi * rho * speed * b**2 * (a + 0.5) * c * (speed + b * (0.5 - a) * iw))
    # z_up = -h: the upward force is L, the pitching moment M; d/dz_up = -d/dh
    return np.stack([-lh, la, -mh, ma], axis=1)  # (s, 4): entries 00, 01, 10, 11


def _projector(modes: AeroelasticModes):
    """(s * 4, n * n) real: Q = A.reshape(-1) @ P, P = w_s phi_i(s)^T phi_j(s) for the 2x2 strip entries ij."""
    shape = np.stack([modes.plunge, modes.twist], axis=1)  # (s, 2, n)
    p = np.einsum("s,sin,sjm->sijnm", modes.width, shape, shape)
    return p.reshape(modes.y.size * 4, modes.n_modes**2)


def generalized_aero_matrix(modes: AeroelasticModes, rho: float, speed: float, omega: float, projector=None):
    """Complex Q (n, n): generalised aerodynamic forces F = Q eta of harmonic motion eta exp(i omega t).

    ``projector``: :func:`_projector` of ``modes``, when the caller evaluates Q many times."""
    if speed <= 0:
        raise ValueError(f"speed must be positive, got {speed}")
    proj = _projector(modes) if projector is None else projector
    a = _strip_matrices(modes, rho, speed, max(float(omega), 0.0))
    return (a.reshape(-1) @ proj).reshape(modes.n_modes, modes.n_modes)


def static_aero_stiffness(modes: AeroelasticModes, rho: float):
    """K_a (n, n) with static aerodynamic generalised forces F = V^2 K_a eta (k = 0, C = 1)."""
    return np.real(generalized_aero_matrix(modes, rho, 1.0, 0.0))


# --- divergence -------------------------------------------------------------------
class DivergenceResult(NamedTuple):
    speed_m_s: float | None  # None: no divergence (no positive real eigenvalue)
    dynamic_pressure_pa: float | None
    eigenvalues: np.ndarray  # of Omega^-2 K_a (1 / (m/s)^2)


def divergence_speed(modes: AeroelasticModes, rho: float = RHO_SEA_LEVEL) -> DivergenceResult:
    """Static divergence speed: lowest V with det(Omega^2 - V^2 K_a) = 0 (module docstring)."""
    ka = static_aero_stiffness(modes, rho)
    lam = np.linalg.eigvals(ka / modes.omega[:, None] ** 2)
    scale = np.max(np.abs(lam)) if lam.size else 0.0
    real_pos = lam.real[(np.abs(lam.imag) <= 1e-9 * max(scale, 1e-300)) & (lam.real > 1e-12 * max(scale, 1e-300))]
    if real_pos.size == 0:
        return DivergenceResult(None, None, lam)
    v = 1.0 / math.sqrt(float(real_pos.max()))
    return DivergenceResult(v, 0.5 * rho * v**2, lam)


# --- p-k flutter --------------------------------------------------------------------
class FlutterResult(NamedTuple):
    """V-g / V-f data and the flutter point of :func:`pk_flutter`.

    ``speeds`` (v,) m/s; ``roots`` (v, n) the p-k eigenvalues p (1/s); ``frequency`` (v, n) rad/s (Im p);
    ``damping`` (v, n) g = 2 Re p / Im p, NaN where the branch is a non-oscillatory (real) root
    (``oscillatory`` False: g is undefined there, the root's decay rate is Re p); ``converged`` (v, n) p-k
    frequency iteration converged; ``iterations`` (v, n). ``flutter_speed_m_s``,
    ``flutter_frequency_rad_s``, ``flutter_mode`` (index of the structural mode the branch starts from)
    are None when no crossing is found in the range. ``failures``: messages of non-converged points.
    """

    speeds: np.ndarray
    roots: np.ndarray
    damping: np.ndarray
    frequency: np.ndarray
    oscillatory: np.ndarray
    converged: np.ndarray
    iterations: np.ndarray
    flutter_speed_m_s: float | None
    flutter_frequency_rad_s: float | None
    flutter_mode: int | None
    rho: float
    failures: tuple

    @property
    def speed_range_m_s(self):
        return float(self.speeds[0]), float(self.speeds[-1])


def _pk_point(modes: AeroelasticModes, proj, rho, speed, guesses, vectors, tol, max_iter, floor, only=None):
    """p-k roots at one speed: per mode r, (p, eigenvector, converged, iterations).

    Starts from the frequency ``guesses[r]``; of the roots at each iterate the one whose modal eigenvector
    is assigned to ``vectors[:, r]`` (a one-to-one MAC assignment of all branches' previous eigenvectors, or the
    structural modes at the first speed) is taken, so branches keep their identity through close frequencies. ``only``: the modes to solve.
    """
    from scipy.optimize import linear_sum_assignment

    n = modes.n_modes
    zeros, eye = np.zeros((n, n)), np.eye(n)
    out = {}

    def eigenpairs(w):
        q = generalized_aero_matrix(modes, rho, speed, w, proj)
        damp = np.diag(2 * modes.zeta * modes.omega) - q.imag / w
        stiff = np.diag(modes.omega**2) - q.real
        return np.linalg.eig(np.block([[zeros, eye], [-stiff, -damp]]))

    def real_root(r, w):
        """The real root (|Im p| <= floor) most like branch r's eigenvector; None if there is none."""
        p, vec = eigenpairs(w)
        keep = np.abs(np.imag(p)) <= floor
        if not keep.any():
            return None
        p, vec = p[keep], vec[:n, keep]
        mac = np.abs(vectors[:, r].conj() @ vec) ** 2 / (
            np.sum(np.abs(vec) ** 2, 0) * np.sum(np.abs(vectors[:, r]) ** 2)
        )
        k = int(np.argmax(mac))
        return p[k], vec[:, k]

    def root(r, w):
        p, vec = eigenpairs(w)
        keep = np.imag(p) > -1e-9 * max(w, 1.0)  # one of each conjugate pair (real roots kept)
        p, vec = p[keep], vec[:n, keep]
        # every branch's reference against every root: MAC, then a one-to-one assignment (so two branches
        # near one frequency never take the same root); branch r gets its assigned root
        mac = np.abs(vectors.conj().T @ vec) ** 2 / np.outer(np.sum(np.abs(vectors) ** 2, 0),
                                                            np.sum(np.abs(vec) ** 2, 0))
        rows, cols = linear_sum_assignment(-mac)
        k = cols[np.flatnonzero(rows == r)[0]]
        return p[k], vec[:, k]

    for r in range(n) if only is None else only:
        w = max(float(guesses[r]), floor)
        p_r, v_r, ok, it, prev = complex(0.0, w), vectors[:, r], False, 0, None
        for it in range(1, max_iter + 1):
            p_r, v_r = root(r, w)
            image = max(float(np.imag(p_r)), floor)
            ok = abs(image - w) <= tol * max(w, floor)
            if ok:
                break
            # fixed point w <- Im p(w) for a few steps, then secant on Im p(w) - w (heavily damped branches
            # make the plain iteration oscillate), the step kept within a factor 2
            w_next = image
            if it > 4 and prev is not None and abs((image - w) - prev[1]) > 0.0:
                w_next = w - (image - w) * (w - prev[0]) / ((image - w) - prev[1])
                w_next = float(np.clip(w_next, 0.5 * w, 2.0 * w + floor))
            prev = (w, image - w)
            w = max(w_next, floor)
        if not ok:
            # no oscillatory fixed point (Im p(w) < w along the branch): the branch has become non-oscillatory and
            # the consistent solution is a real root at k ~ 0, the one most like the branch's eigenvector
            real = real_root(r, floor)
            if real is not None:
                (p_r, v_r), ok = real, True
        out[r] = (p_r, v_r, ok, it)
    return out


def pk_flutter(modes: AeroelasticModes, speeds, rho: float = RHO_SEA_LEVEL, tol: float = 1e-7,
               max_iter: int = 60, refine: bool = True) -> FlutterResult:
    """The p-k method (module docstring) over the increasing ``speeds`` (m/s); flutter point refined by Brent.

    Branches are tracked from speed to speed by their eigenvectors (MAC) and frequencies (guess: linear
    extrapolation of the last two speeds). A branch whose frequency falls to ~0 is a non-oscillatory root
    (overdamped, or static divergence when Re p > 0), not flutter.
    """
    from scipy.optimize import brentq

    speeds = np.asarray(speeds, float)
    if speeds.ndim != 1 or speeds.size < 2 or np.any(speeds <= 0) or np.any(np.diff(speeds) <= 0):
        raise ValueError("speeds must be a 1-D increasing array of at least two positive speeds (m/s)")
    if not rho > 0:
        raise ValueError(f"rho must be a positive air density (kg/m^3), got {rho!r}")
    n = modes.n_modes
    proj = _projector(modes)
    floor = 1e-6 * float(modes.omega.min())
    roots = np.zeros((speeds.size, n), complex)
    vecs = np.zeros((speeds.size, n, n), complex)
    f = np.zeros((speeds.size, n))
    conv = np.zeros((speeds.size, n), bool)
    its = np.zeros((speeds.size, n), int)
    failures = []
    guesses, vectors = modes.omega.copy(), np.eye(n, dtype=complex)
    for i, v in enumerate(speeds):
        if i >= 2:
            guesses = np.maximum(2 * f[i - 1] - f[i - 2], floor)
        elif i == 1:
            guesses = f[0]
        for r, (p, vec, ok, it) in _pk_point(modes, proj, rho, v, guesses, vectors, tol, max_iter, floor).items():
            roots[i, r], vecs[i, :, r], f[i, r] = p, vec, max(p.imag, 0.0)
            conv[i, r], its[i, r] = ok, it
            if not ok:
                failures.append(f"p-k frequency iteration did not converge at V = {v:.4g} m/s, mode {r + 1} "
                                f"({it} iterations)")
        vectors = vecs[i]
    oscillatory = f > 1e3 * floor
    g = np.where(oscillatory, 2 * np.real(roots) / np.where(oscillatory, f, 1.0), np.nan)
    # lowest zero crossing of g from below on an oscillatory branch
    best = None
    for r in range(n):
        for i in range(speeds.size - 1):
            if oscillatory[i, r] and oscillatory[i + 1, r] and g[i, r] < 0 <= g[i + 1, r]:
                if best is None or speeds[i] < speeds[best[1]]:
                    best = (r, i)
                break
    vf = wf = mode = None
    if best is not None:
        r, i = best
        mode = r
        vf, wf = float(speeds[i + 1]), float(f[i + 1, r])
        if refine:
            last = {}

            def g_at(v):
                frac = (v - speeds[i]) / (speeds[i + 1] - speeds[i])
                guess = f[i] + frac * (f[i + 1] - f[i])
                p, _, ok, _ = _pk_point(modes, proj, rho, v, guess, vecs[i], tol, max_iter, floor, only=[r])[r]
                if not ok:
                    failures.append(f"p-k did not converge while refining the flutter point at V = {v:.6g} m/s")
                last["p"] = p
                return 2 * p.real / max(p.imag, floor)

            # scipy is unannotated: without full_output brentq returns the root alone
            vf = float(cast(float, brentq(g_at, speeds[i], speeds[i + 1], xtol=1e-6 * speeds[i + 1])))
            g_at(vf)
            wf = float(last["p"].imag)
    return FlutterResult(speeds, roots, g, f, oscillatory, conv, its, vf, wf, mode, float(rho), tuple(failures))


# --- figure -------------------------------------------------------------------------
def flutter_figure(result: FlutterResult, title: str = "", divergence_m_s: float | None = None,
                   mode_labels=None):
    """V-g and V-f diagram (two stacked panels) of a :class:`FlutterResult`; returns the figure."""
    import matplotlib.pyplot as plt

    fig, (ax_g, ax_f) = plt.subplots(2, 1, figsize=(7, 6.5), sharex=True)
    n = result.damping.shape[1]
    for r in range(n):
        label = mode_labels[r] if mode_labels is not None else f"mode {r + 1}"
        ax_g.plot(result.speeds, result.damping[:, r], label=label)
        ax_f.plot(result.speeds, result.frequency[:, r], label=label)
    ax_g.axhline(0.0, color="k", lw=0.8)
    for ax in (ax_g, ax_f):
        if result.flutter_speed_m_s is not None:
            ax.axvline(result.flutter_speed_m_s, color="r", ls="--", lw=1,
                       label=f"flutter {result.flutter_speed_m_s:.1f} m/s" if ax is ax_g else None)
        if divergence_m_s is not None and divergence_m_s <= result.speeds[-1]:
            ax.axvline(divergence_m_s, color="m", ls=":", lw=1,
                       label=f"divergence {divergence_m_s:.1f} m/s" if ax is ax_g else None)
        ax.grid(alpha=0.3)
    if result.flutter_speed_m_s is not None:
        ax_f.plot([result.flutter_speed_m_s], [result.flutter_frequency_rad_s], "ro")
    lim = np.nanmax(np.abs(result.damping)) if np.any(result.oscillatory) else 0.0
    ax_g.set_ylim(max(-1.0, -1.05 * lim), min(0.5, 1.05 * lim) if lim > 0 else 0.1)
    ax_g.set_ylabel("damping g = 2 Re p / Im p")
    ax_f.set_ylabel("frequency (rad/s)")
    ax_f.set_xlabel("airspeed (m/s)")
    ax_g.legend(fontsize=8, loc="lower left")
    ax_g.set_title(title or "p-k method, Theodorsen strip theory", fontsize=9)
    fig.tight_layout()
    return fig


# --- reference wings --------------------------------------------------------------------
def uniform_wing_modes(semi_span, chord, elastic_axis, mass_center, mass_per_length, pitch_inertia, ei, gj,
                       n_bending: int = 3, n_torsion: int = 3, n_stations: int = 32, lift_slope=2 * np.pi,
                       meta=None) -> AeroelasticModes:
    """Coupled modes of a uniform straight cantilever wing by Rayleigh-Ritz.

    Trial functions: ``n_bending`` uncoupled clamped-free Euler-Bernoulli bending shapes and ``n_torsion``
    uncoupled torsion shapes sin((2j - 1) pi y / 2L). Kinetic energy per span 1/2 [m z'^2 - 2 m x_c z' a' +
    I_a a'^2] with x_c = (mass_center - elastic_axis) c the centre-of-mass offset aft of the elastic axis
    (inertial bending-torsion coupling), I_a = ``pitch_inertia`` about the elastic axis (kg m^2/m); strain
    energy 1/2 [EI z''^2 + GJ a'^2]. Integrals by 64-point Gauss-Legendre; the aerodynamic stations are
    ``n_stations`` Gauss-Legendre points with their weights as widths (so strip integrals are quadratures).
    """
    xg, wg = np.polynomial.legendre.leggauss(64)
    y = 0.5 * semi_span * (xg + 1)
    w = 0.5 * semi_span * wg
    xi = y / semi_span
    psi = np.stack([cantilever_bending_shape(xi, i) for i in range(1, n_bending + 1)], 1)
    psi2 = np.stack([cantilever_bending_shape(xi, i, 2) for i in range(1, n_bending + 1)], 1) / semi_span**2
    lam = (2 * np.arange(1, n_torsion + 1) - 1) * np.pi / (2 * semi_span)
    theta = np.sin(y[:, None] * lam)
    dtheta = np.cos(y[:, None] * lam) * lam
    s_a = mass_per_length * (mass_center - elastic_axis) * chord
    m_bb = mass_per_length * (psi.T * w) @ psi
    m_bt = -s_a * (psi.T * w) @ theta
    m_tt = pitch_inertia * (theta.T * w) @ theta
    mass = np.block([[m_bb, m_bt], [m_bt.T, m_tt]])
    k_bb = ei * (psi2.T * w) @ psi2
    k_tt = gj * (dtheta.T * w) @ dtheta
    stiff = np.block([[k_bb, np.zeros((n_bending, n_torsion))], [np.zeros((n_torsion, n_bending)), k_tt]])
    from scipy.linalg import eigh

    w2, vec = eigh(stiff, mass)  # vec^T M vec = I: mass-normalised
    xs, ws = np.polynomial.legendre.leggauss(n_stations)
    ys = 0.5 * semi_span * (xs + 1)
    psi_s = np.stack([cantilever_bending_shape(ys / semi_span, i) for i in range(1, n_bending + 1)], 1)
    theta_s = np.sin(ys[:, None] * lam)
    info = {"method": f"Rayleigh-Ritz, {n_bending} cantilever bending + {n_torsion} torsion shapes",
            "semi_span_m": semi_span, "chord_m": chord, "elastic_axis": elastic_axis, "mass_center": mass_center}
    return AeroelasticModes(np.sqrt(w2), psi_s @ vec[:n_bending], theta_s @ vec[n_bending:], ys,
                            0.5 * semi_span * ws, chord, elastic_axis, lift_slope, 0.0, dict(info, **(meta or {})))


GOLAND = {"semi_span": 6.096, "chord": 1.8288, "elastic_axis": 0.33, "mass_center": 0.43, "mass_per_length": 35.71,
          "pitch_inertia": 8.64, "ei": 9.77e6, "gj": 0.987e6}
GOLAND_PUBLISHED = {
    "flutter_speed_m_s": 137.2,
    "flutter_frequency_rad_s": 70.7,
    "source": "Goland (1945), strip theory; as quoted in issue 21 and e.g. Patil, Hodges & Cesnik (2001)",
}


def goland_wing(n_bending: int = 3, n_torsion: int = 3, n_stations: int = 32) -> AeroelasticModes:
    """The Goland wing (Goland 1945; :data:`GOLAND`) by :func:`uniform_wing_modes`, thin-airfoil lift slope 2 pi."""
    return uniform_wing_modes(**GOLAND, n_bending=n_bending, n_torsion=n_torsion, n_stations=n_stations,
                              meta={"name": "Goland wing"})


def typical_section(mass, static_moment, pitch_inertia, k_plunge, k_pitch, chord, elastic_axis,
                    lift_slope=2 * np.pi, span: float = 1.0) -> AeroelasticModes:
    """A rigid two-DOF section (plunge spring ``k_plunge`` N/m, pitch spring ``k_pitch`` N m/rad) of span ``span``.

    ``static_moment`` = m x_c (kg m, centre of mass aft of the elastic axis positive), ``pitch_inertia`` about the
    elastic axis. One aerodynamic station of width ``span``; closed-form divergence
    q_D = k_pitch / (span c CL_alpha e), e = (elastic_axis - 1/4) c.
    """
    from scipy.linalg import eigh

    m = np.array([[mass, -static_moment], [-static_moment, pitch_inertia]])
    k = np.diag([k_plunge, k_pitch])
    w2, vec = eigh(k, m)
    return AeroelasticModes(np.sqrt(w2), vec[:1], vec[1:], [0.5 * span], span, chord, elastic_axis, lift_slope,
                            0.0, {"name": "typical section"})


def modes_from_nodes(y_nodes, omega, plunge_nodes, twist_nodes, chord, elastic_axis, lift_slope=2 * np.pi,
                     zeta=0.0, meta=None) -> AeroelasticModes:
    """Modes sampled at beam nodes y_0 = 0 (root) < y_1 < ... (values at the root included) -> strips.

    The strips are the element midpoints, values there the mean of the two end nodes (trapezoidal); ``chord``
    and ``elastic_axis`` are callables of y or scalars.
    """
    y_nodes = np.asarray(y_nodes, float)
    pl, tw = np.asarray(plunge_nodes, float), np.asarray(twist_nodes, float)
    if y_nodes.ndim != 1 or np.any(np.diff(y_nodes) <= 0):
        raise ValueError("y_nodes must be increasing")
    mid = 0.5 * (y_nodes[1:] + y_nodes[:-1])

    def ev(f):
        return f(mid) if callable(f) else f

    return AeroelasticModes(omega, 0.5 * (pl[1:] + pl[:-1]), 0.5 * (tw[1:] + tw[:-1]), mid, np.diff(y_nodes),
                            ev(chord), ev(elastic_axis), ev(lift_slope), zeta, meta)


def flutter_summary(modes: AeroelasticModes, speeds, rho: float = RHO_SEA_LEVEL) -> tuple[dict, FlutterResult,
                                                                                             DivergenceResult]:
    """(JSON-ready dict, p-k result, divergence result) over ``speeds``: the flutter.json payload's numbers."""
    res = pk_flutter(modes, speeds, rho)
    div = divergence_speed(modes, rho)
    lo, hi = res.speed_range_m_s
    div_in = div.speed_m_s if div.speed_m_s is not None and div.speed_m_s <= hi else None
    out = {
        "flutter_speed_m_s": res.flutter_speed_m_s,
        "flutter_frequency_rad_s": res.flutter_frequency_rad_s,
        "flutter_frequency_hz": None
        if res.flutter_frequency_rad_s is None
        else res.flutter_frequency_rad_s / (2 * np.pi),
        "flutter_mode": None if res.flutter_mode is None else res.flutter_mode + 1,
        "divergence_speed_m_s": div_in,
        "divergence_speed_eigenvalue_m_s": div.speed_m_s,  # the eigenproblem needs no range: also beyond it
        "searched_speed_range_m_s": [lo, hi],
        "air_density_kg_m3": float(rho),
        "method": (
            "p-k (Hassig) with Theodorsen unsteady strip theory, C(k) from Hankel functions; divergence "
            "from the steady (k = 0) aerodynamic stiffness eigenproblem"
        ),
        "structural_frequencies_rad_s": [float(w) for w in modes.omega],
        "p_k_converged_everywhere": bool(res.converged.all()),
        "p_k_failures": list(res.failures),
        "modes": dict(modes.meta),
    }
    return out, res, div


def aero_active(modes: AeroelasticModes, rtol: float = 1e-6) -> tuple[AeroelasticModes, np.ndarray]:
    """(the modes the strip aerodynamics act on, their indices): drops modes without plunge or twist at the
    stations (in-plane / chordwise bending), whose p-k branch would be the structural mode at g = 0 exactly.

    Participation of mode r: sqrt(sum_s width (plunge^2 + (chord twist)^2)); kept above ``rtol`` x the largest.
    """
    part = np.sqrt(np.einsum("s,sn->n", modes.width, modes.plunge**2 + (modes.chord[:, None] * modes.twist) ** 2))
    keep = np.flatnonzero(part > rtol * part.max())
    return modes.select(keep), keep


WING_ROM_TORSION_FORMS = (
    "'area1:z'..'area6:z' with 'area1:ry'..'area6:ry' (plunge of the elastic axis and nose-up twist, rad, at the "
    "six load-area centres of rom.aero.WingPlanform), or the virtual modal test's sensor pairs 'p01:z'..'p12:z' "
    "(odd: 10 % chord, even: 80 % chord, at y = 0.25, 0.5, ..., 1.5 m; rom.articles._wing)")


def wing_modes_from_rom(model, planform=None, lift_slope=None, rtol: float = 1e-6) -> AeroelasticModes:
    """:class:`AeroelasticModes` of a wing :class:`rom.ModalROM` of the seed-001 wing (its linear part).

    Twist comes from ``area<i>:ry`` rows (preferred) or from leading/trailing-edge sensor pairs
    (:data:`WING_ROM_TORSION_FORMS`); a ROM with neither carries no torsion and is refused (ValueError).
    Stations: strip centres with equal widths (areas), or the sensor stations with trapezoidal weights from the
    clamped root (sensors). Chord, elastic axis (35 % chord, a stand-in assumption) and section lift slope
    (stand-in NACA 4415, 0.95 x 2 pi) from ``planform`` / :mod:`rom.aero._tables`. Modes without plunge or twist
    (in-plane) are dropped (:func:`aero_active`).
    """
    from ._strip import N_AREAS, WingPlanform
    from ._tables import SECTION_LIFT_SLOPE

    planform = WingPlanform() if planform is None else planform
    cla = SECTION_LIFT_SLOPE if lift_slope is None else lift_slope
    dofs = list(model.dofs)
    phi = np.asarray(model.phi, float)
    area_z = [f"area{i}:z" for i in range(1, N_AREAS + 1)]
    area_ry = [f"area{i}:ry" for i in range(1, N_AREAS + 1)]
    sensors = [f"p{k:02d}:z" for k in range(1, 13)]
    ea = planform.elastic_axis
    if all(d in dofs for d in area_z + area_ry):
        edges, y = planform.stations()
        plunge = phi[[dofs.index(d) for d in area_z]]
        twist = phi[[dofs.index(d) for d in area_ry]]
        width, form = np.diff(edges), "area<i>:z / area<i>:ry rows"
    elif all(d in dofs for d in sensors):
        from ..articles._wing import SENSOR_CHORD, SENSOR_STATIONS

        y = np.asarray(SENSOR_STATIONS, float)
        c = planform.chord(y)
        x_le, x_te = (SENSOR_CHORD[0] - ea) * c, (SENSOR_CHORD[1] - ea) * c  # aft of the elastic axis
        z_le = phi[[dofs.index(d) for d in sensors[0::2]]]
        z_te = phi[[dofs.index(d) for d in sensors[1::2]]]
        # z(x) = z_ea - x alpha (nose-up twist lowers points aft of the axis)
        twist = (z_le - z_te) / (x_te - x_le)[:, None]
        plunge = z_le + x_le[:, None] * twist
        nodes = np.concatenate([[0.0], y])
        width = np.diff(nodes) * 0.5 + np.append(np.diff(nodes)[1:], 0.0) * 0.5  # trapezoid, zero at the root
        form = "leading/trailing-edge sensor pairs p01..p12"
    else:
        raise ValueError(f"the wing model carries no torsion: flutter needs {WING_ROM_TORSION_FORMS}; "
                         f"it has DOFs {dofs}")
    modes = AeroelasticModes(model.omega, plunge, twist, y, width, planform.chord(y), ea, cla, model.zeta,
                             {"source": str(model.meta.get("source", "wing ROM")), "torsion_from": form,
                              "elastic_axis": ea, "lift_slope_per_rad": float(cla)})
    active, keep = aero_active(modes, rtol)
    return active.with_meta(model_modes_used=[int(k) + 1 for k in keep])
