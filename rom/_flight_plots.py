"""Figures of the flight and gust studies in the layout of seed 001, Figs. 16-22 (STAND-IN data).

``plot_flight_state``: altitude, pitch angle, angle of attack (Figs. 16-18);
``plot_wing_loads``: wing lift, drag, pitch moment and wingtip vertical
response (Figs. 19-22), each for several variants (nonlinear / linear wing
ROM, rigid wing) overlaid; ``plot_gust_envelope``: peak root bending moment,
wingtip deflection and load factor against gust gradient length.
Titles say that aircraft, tables and wing are stand-ins.
"""

from __future__ import annotations

import numpy as np

STANDIN = "stand-in UAV, aero tables and wing ROM (synthetic)"


def _fig(n):
    import matplotlib.pyplot as plt  # the caller's backend (inline in notebooks, Agg headless)

    fig, axes = plt.subplots(n, 1, figsize=(9, 2.3 * n), sharex=True)
    # one Axes when n == 1: atleast_1d wraps it in an object array (numpy's stubs take array-likes only)
    return fig, np.atleast_1d(axes)  # pyright: ignore[reportArgumentType, reportCallIssue]


def _landed_mask(res):
    t = np.asarray(res.t)
    td = np.asarray(res.touchdown)
    end = td[0] if bool(np.asarray(res.landed)) else t[-1]
    return t <= end + 1e-9


def _label_histories(fig, ax, ylabels, title):
    """Shared finish of the stacked time-history panels: labels, legend, title, grid."""
    for a, label in zip(ax, ylabels):
        a.set_ylabel(label)
        a.grid(alpha=0.3)
    ax[-1].set_xlabel("time (s)")
    ax[0].legend(loc="upper right", fontsize=8)
    ax[0].set_title(title, fontsize=9)
    fig.tight_layout()
    return fig


def plot_flight_state(results: dict):
    """Figs. 16-18: altitude, pitch, angle of attack vs time for each variant."""
    fig, ax = _fig(3)
    for label, res in results.items():
        m = _landed_mask(res)
        t = np.asarray(res.t)[m]
        rb = np.asarray(res.rb)[m]
        ax[0].plot(t, rb[:, 1], label=label, lw=1)
        ax[1].plot(t, np.degrees(rb[:, 4]), lw=1)
        ax[2].plot(t, np.degrees(np.asarray(res.alpha)[m]), lw=1)
    return _label_histories(fig, ax, ["altitude (m)", "pitch angle (deg)", "angle of attack (deg)"],
                            f"Mission (cf. seed 001 Figs. 16-18) -- {STANDIN}")


def plot_wing_loads(results: dict):
    """Figs. 19-22: lift, drag, pitch moment of the (half-)wing and wingtip vertical displacement."""
    fig, ax = _fig(4)
    for label, res in results.items():
        m = _landed_mask(res)
        t = np.asarray(res.t)[m]
        ax[0].plot(t, np.asarray(res.wing_lift)[m], label=label, lw=0.8)
        ax[1].plot(t, np.asarray(res.wing_drag)[m], lw=0.8)
        ax[2].plot(t, np.asarray(res.wing_moment)[m], lw=0.8)
        ax[3].plot(t, 1e3 * np.asarray(res.tip_z)[m], lw=0.8)
    ax[0].axhline(800.0, color="k", ls=":", lw=0.8)
    ax[0].text(0.01, 0.9, "800 N: onset of nonlinear deformation (seed)", transform=ax[0].transAxes, fontsize=7)
    return _label_histories(fig, ax, ["wing lift (N)", "wing drag (N)", "pitch moment (N m)", "wingtip z (mm)"],
                            f"Composite wing in flight (cf. seed 001 Figs. 19-22) -- {STANDIN}")


def plot_gust_envelope(sweep: dict):
    """Peak root moment, tip deflection and load factor vs gradient length, per speed (largest amplitude solid)."""
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(1, 3, figsize=(13, 3.8))
    L = np.asarray(sweep["gradient_length_m"])
    A = np.asarray(sweep["amplitude"])
    V = np.asarray(sweep["speed_m_s"])
    amps = np.unique(A)
    for j, v in enumerate(np.unique(V)):
        color = f"C{j}"
        for a in amps:
            m = (V == v) & (A == a)
            order = np.argsort(L[m])
            style = "-" if a == amps.max() else ":"
            lab = f"{v:.0f} m/s" if a == amps.max() else None
            ax[0].plot(L[m][order], np.asarray(sweep["max_root_moment_nm"])[m][order], style, color=color, label=lab)
            ax[1].plot(L[m][order], 1e3 * np.asarray(sweep["max_tip_deflection_m"])[m][order], style, color=color)
            ax[2].plot(L[m][order], np.asarray(sweep["max_load_factor"])[m][order], style, color=color)
    ax[0].set_ylabel("peak root bending moment (N m)")
    ax[1].set_ylabel("peak wingtip deflection (mm)")
    ax[2].set_ylabel("peak load factor")
    for a in ax:
        a.set_xlabel("gust gradient H (m)")
        a.grid(alpha=0.3)
    ax[0].legend(fontsize=8, title=f"solid: amplitude {amps.max():g} x U_ds", title_fontsize=7)
    fig.suptitle(f"1-cosine gust envelope (CS-25.341 form), level flight -- {STANDIN}", fontsize=9)
    fig.tight_layout()
    return fig


def plot_rigid_vs_flexible(comparison: dict):
    """The papers' comparison (:func:`rom.rigid_vs_flexible`): trim angle of attack, half-wing lift at the
    rigid wing's trim angle of attack, tip deflection and root bending moment at trim against airspeed for the
    rigid, linear-flexible and nonlinear-flexible wing; with ``comparison["mission"]``, the altitude hold
    error of each variant."""
    import matplotlib.pyplot as plt

    mission = comparison.get("mission")
    n = 5 if mission else 4
    fig, ax = plt.subplots(1, n, figsize=(3.3 * n, 3.6))
    v = np.asarray(comparison["speeds_m_s"])
    labels = {"rigid": "rigid wing", "linear": "linear-flexible", "nonlinear": "nonlinear-flexible"}
    styles = {"rigid": ("k", "s", "-"), "linear": ("C0", "o", "--"), "nonlinear": ("C3", "^", "-")}
    for key, label in labels.items():
        c, m, ls = styles[key]
        tr = comparison["trim"][key]
        kw = dict(color=c, marker=m, ls=ls, label=label, ms=4)
        ax[0].plot(v, tr["alpha_deg"], **kw)
        ax[1].plot(v, comparison["fixed_alpha"][key]["wing_lift_n"], **kw)
        ax[2].plot(v, tr["tip_deflection_mm"], **kw)
        ax[3].plot(v, tr["root_moment_nm"], **kw)
    for a, yl in zip(ax, ("trim angle of attack (deg)", "half-wing lift at the rigid\ntrim angle of attack (N)",
                          "tip deflection at trim (mm)", "root bending moment at trim (N m)")):
        a.set_xlabel("airspeed (m/s)")
        a.set_ylabel(yl)
        a.grid(alpha=0.3)
    if mission:
        keys = [k for k in labels if k in mission]
        err = [mission[k]["altitude_hold_error_m"] or np.nan for k in keys]
        ax[4].bar(range(len(keys)), err, color=[styles[k][0] for k in keys])
        ax[4].set_xticks(range(len(keys)), [labels[k] for k in keys], rotation=20, fontsize=7)
        ax[4].set_ylabel("mission altitude hold error (m)")
        ax[4].grid(alpha=0.3, axis="y")
    ax[0].legend(fontsize=7)
    fig.suptitle(f"Rigid vs linear vs nonlinear flexible wing, level flight at {comparison['altitude_m']:.0f} m "
                 f"-- {STANDIN}", fontsize=9)
    fig.tight_layout()
    return fig
