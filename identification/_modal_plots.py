"""Figures of a modal identification (matplotlib; return the Figure, the caller saves it).

* :func:`plot_stabilisation`  poles per order over the sum of |FRF|, selected poles marked
* :func:`plot_frf_fit`        measured vs synthesised FRFs (magnitude and phase)
* :func:`plot_mac`            MAC matrix between two mode sets (auto-MAC by default)
"""

from __future__ import annotations

import numpy as np

from ._modal_tools import mac
from ._plscf import STATUS_LABELS

_STYLE = {0: ("x", "0.65", 12), 1: ("o", "tab:orange", 10), 2: ("D", "tab:purple", 10),
          3: ("v", "tab:cyan", 10), 4: ("o", "tab:green", 14)}


def plot_stabilisation(diagram, selected=None, title=None, ax=None):
    import matplotlib.pyplot as plt

    fig, ax = (ax.figure, ax) if ax is not None else plt.subplots(figsize=(10, 5.5))
    for k in range(5):
        m = diagram.status == k
        marker, color, size = _STYLE[k]
        ax.scatter(diagram.freq_hz[m], diagram.order[m], s=size, marker=marker, c=color,
                   linewidths=0.8 if marker == "x" else 0, label=f"{STATUS_LABELS[k]} ({int(m.sum())})")
    if selected is not None and len(selected):
        ax.scatter(diagram.freq_hz[selected], diagram.order[selected], s=90, facecolors="none",
                   edgecolors="red", linewidths=1.5, label=f"selected ({len(selected)})", zorder=5)
        for f in diagram.freq_hz[selected]:
            ax.axvline(f, color="red", lw=0.4, alpha=0.5)
    ax.set_xlabel("frequency [Hz]")
    ax.set_ylabel("model order")
    ax.set_xlim(diagram.fmin, diagram.fmax)
    if diagram.frf_sum is not None:
        ax2 = ax.twinx()
        ax2.semilogy(diagram.frf_freq, diagram.frf_sum, color="k", lw=0.8, alpha=0.7)
        ax2.set_ylabel("sum |H| (all FRFs)")
    ax.legend(loc="upper left", fontsize=7, framealpha=0.85)
    ax.set_title(title or "pLSCF stabilisation diagram")
    return fig


def plot_frf_fit(measured, synthesized, pairs=None, max_pairs=4, title=None):
    """Measured (FRFData) vs synthesised (FRFData) for up to ``max_pairs`` (output, input) index pairs."""
    import matplotlib.pyplot as plt

    if pairs is None:
        drive = [(measured.outputs.index(n), j) for j, n in enumerate(measured.inputs) if n in measured.outputs]
        others = [(o, 0) for o in range(len(measured.outputs)) if (o, 0) not in drive]
        pairs = (drive + others)[:max_pairs]
    fig, axes = plt.subplots(2, len(pairs), figsize=(3.6 * len(pairs), 5.5), sharex=True, squeeze=False)
    for c, (o, i) in enumerate(pairs):
        m, s = measured.frf[o, i], synthesized.frf[o, i]
        axes[0, c].semilogy(measured.freq, np.abs(m), "k", lw=1.0, label="measured")
        axes[0, c].semilogy(synthesized.freq, np.abs(s), "r--", lw=1.0, label="synthesised")
        axes[0, c].semilogy(measured.freq, np.abs(m - s), color="0.6", lw=0.6, label="difference")
        axes[1, c].plot(measured.freq, np.degrees(np.angle(m)), "k", lw=1.0)
        axes[1, c].plot(synthesized.freq, np.degrees(np.angle(s)), "r--", lw=1.0)
        axes[0, c].set_title(f"{measured.outputs[o]} / {measured.inputs[i]}", fontsize=9)
        axes[1, c].set_xlabel("frequency [Hz]")
    axes[0, 0].set_ylabel(f"|H| ({measured.kind})")
    axes[1, 0].set_ylabel("phase [deg]")
    axes[0, 0].legend(fontsize=7)
    fig.suptitle(title or "measured vs synthesised FRFs")
    fig.tight_layout()
    return fig


def plot_mac(phi_a, phi_b=None, labels_a=None, labels_b=None, title=None):
    import matplotlib.pyplot as plt

    m = mac(phi_a, phi_b)
    fig, ax = plt.subplots(figsize=(1.0 + 0.45 * m.shape[1], 0.8 + 0.45 * m.shape[0]))
    im = ax.imshow(m, vmin=0, vmax=1, cmap="viridis")
    for (r, c), v in np.ndenumerate(m):
        ax.text(c, r, f"{v:.2f}", ha="center", va="center", fontsize=6, color="w" if v < 0.6 else "k")
    ax.set_xticks(range(m.shape[1]), labels_b or [str(k + 1) for k in range(m.shape[1])], rotation=90, fontsize=7)
    ax.set_yticks(range(m.shape[0]), labels_a or [str(k + 1) for k in range(m.shape[0])], fontsize=7)
    fig.colorbar(im, ax=ax, shrink=0.8, label="MAC")
    ax.set_title(title or ("auto-MAC" if phi_b is None else "MAC"), fontsize=9)
    return fig
