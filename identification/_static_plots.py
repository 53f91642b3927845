"""Load-displacement plot of a static identification (like Figs. 8 and 10 of the seed papers)."""

from __future__ import annotations

from typing import TYPE_CHECKING, Protocol

import numpy as np

from ._static_fit import solve_static

if TYPE_CHECKING:
    import rom

    from ._static_test import StaticTest


class PlottedFit(Protocol):
    """What :func:`plot_static_fit` reads of a fit: a :class:`StaticFit` has it (so does the CLI's view of an
    admissible fit)."""

    @property
    def test(self) -> StaticTest: ...
    @property
    def model(self) -> rom.ModalROM: ...
    @property
    def method(self) -> str: ...
    @property
    def rms(self) -> float: ...
    @property
    def rms_linear(self) -> float: ...
    @property
    def predicted(self) -> np.ndarray: ...


def _dense_forces(test, dofs, n):
    """Forces along the test's load path, sampled densely from zero to the largest step (one direction)."""
    axis = test.load_axis()
    f = test.force_matrix(dofs)
    order = np.argsort(np.abs(axis))
    ref = order[-1]
    pattern = f[ref] / axis[ref]
    s = np.linspace(0.0, axis[ref], n)
    return s, s[:, None] * pattern[None, :]


def plot_static_fit(fit: PlottedFit, dof: str | None = None, extra: dict | None = None, title: str | None = None,
                    ax=None, n_curve: int = 60):
    """Test points, the identified ROM's curve and the linear ROM's curve at ``dof`` (default: first measured).

    ``extra``: {label: StaticFit} more identified curves (e.g. a one-mode fit).
    For tests with one load direction the curves are equilibria along that
    direction from zero load; otherwise the ROMs are shown at the test steps.
    Displacements are flipped to positive when the test's are negative (the
    axis label says so).  Returns the figure.
    """
    import matplotlib.pyplot as plt

    test = fit.test
    dof = test.measured_dofs[0] if dof is None else dof
    if dof not in test.measured_dofs:
        raise ValueError(f"dof must be one of the measured DOFs {list(test.measured_dofs)}, got {dof!r}")
    j = test.measured_dofs.index(dof)
    meas = test.displacement_matrix()[:, j]
    axis = test.load_axis()
    sign = -1.0 if np.sum(meas) < 0 else 1.0
    xsign = -1.0 if np.sum(axis) < 0 else 1.0
    if ax is None:
        fig, ax = plt.subplots(figsize=(6.4, 4.4))
    else:
        fig = ax.figure
    ax.plot(xsign * axis, sign * meas * 1e3, "o", color="k", label=f"test ({test.label or 'static test'})"[:70])
    fits = {f"identified ROM, {fit.method} (RMS {fit.rms * 1e3:.2f} mm)": fit}
    fits.update(extra or {})
    single = test.n_load_directions() == 1
    for k, (label, f) in enumerate(fits.items()):
        model = f.model
        row = model.dof_index(dof)
        if single:
            s, forces = _dense_forces(test, model.dofs, n_curve)
            q = np.asarray(solve_static(model, forces, throw=False))
            ax.plot(xsign * s, sign * (q @ np.asarray(model.phi)[row]) * 1e3, "-" if k == 0 else "-.", label=label)
            if k == 0:
                lin = np.asarray(model.modal_load(forces) / model.omega**2) @ np.asarray(model.phi)[row]
                ax.plot(xsign * s, sign * lin * 1e3, "--", color="0.5",
                        label=f"linear ROM (RMS {fit.rms_linear * 1e3:.2f} mm)")
        else:
            ax.plot(xsign * axis, sign * f.predicted[:, test.measured_dofs.index(dof)] * 1e3, "x", label=label)
    ax.set_xlabel(("-" if xsign < 0 else "") + "load [N]")
    ax.set_ylabel(f"{'-' if sign < 0 else ''}{dof} displacement [mm]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title(title or f"static identification at {dof}", fontsize=9)
    return fig
