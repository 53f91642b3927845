"""A documented STAND-IN nonlinear ROM of the composite wing (for flight and gust work).

Used until (and unless) the identified wing ROM of the static-identification
stage is available (``ctx.artifacts["wing_rom"]``).  Synthetic, built from the
seed's published numbers only:

* three modes: first flap bending at 30.03 Hz (Table 2, mode 1), first torsion
  at 104.23 Hz (Table 2, mode 3) and second flap bending at 194.89 Hz (Table 2,
  mode 5).  Modes 2 and 4 (93.24, 121.06 Hz) are taken to be in-plane
  (chordwise) modes that vertical aerodynamic loads do not excite -- an
  assumption, the seed publishes no mode shapes;
* shapes of a uniform cantilever (Euler-Bernoulli bending, sin(pi y / 2L)
  torsion) at the six load areas (strip centres), the tip (``tip:z``,
  ``tip:ry`` = twist, nose-up positive) and ``area<i>:ry``;
* mass normalisation and the cubic hardening b_111 of the first mode fitted by
  least squares to the static test (Table 3: 54 N -> 4.50 mm ... 1080 N ->
  72.25 mm, load spread over the six areas in Schrenk proportions); both
  bending modes get the same (tip-normalised) modal mass, as for a uniform beam;
* torsional modal inertia 0.02 kg m^2 (stand-in; gives about -0.5 deg tip twist
  in cruise), damping 2 % in every mode (stand-in).
"""

from __future__ import annotations

from typing import cast

import numpy as np

from .._data import seed_data
from .._model import ModalROM
from ._strip import N_AREAS, WingPlanform


def cantilever_beta(mode: int) -> float:
    """Root beta_n of cos(beta) cosh(beta) = -1 (uniform clamped-free beam, mode n = 1, 2, ...)."""
    from scipy.optimize import brentq

    if not isinstance(mode, (int, np.integer)) or mode < 1:
        raise ValueError(f"mode must be a positive integer, got {mode!r}")
    guess = (mode - 0.5) * np.pi  # the roots approach (n - 1/2) pi from either side
    # scipy is unannotated: without full_output brentq returns the root alone
    return float(cast(float, brentq(lambda b: np.cos(b) * np.cosh(b) + 1.0, guess - 0.6, guess + 0.6, xtol=1e-14)))


def cantilever_bending_shape(xi, mode: int, derivative: int = 0):
    """Uniform cantilever bending mode ``mode`` (1, 2, ...) at xi = y / L, tip value 1.

    ``derivative`` = 0, 1 or 2: the shape or its first / second derivative with respect to xi
    (divide by L or L^2 for d/dy).
    """
    if derivative not in (0, 1, 2):
        raise ValueError(f"derivative must be 0, 1 or 2, got {derivative!r}")
    b = cantilever_beta(mode)
    sigma = (np.cosh(b) + np.cos(b)) / (np.sinh(b) + np.sin(b))
    x = b * np.asarray(xi, float)
    if derivative == 0:
        psi = np.cosh(x) - np.cos(x) - sigma * (np.sinh(x) - np.sin(x))
    elif derivative == 1:
        psi = b * (np.sinh(x) + np.sin(x) - sigma * (np.cosh(x) - np.cos(x)))
    else:
        psi = b**2 * (np.cosh(x) + np.cos(x) - sigma * (np.sinh(x) + np.sin(x)))
    tip = np.cosh(b) - np.cos(b) - sigma * (np.sinh(b) - np.sin(b))
    return psi / tip


def cantilever_bending_slope(xi, mode: int, length: float):
    return cantilever_bending_shape(xi, mode, derivative=1) / length


def standin_wing_rom(
    planform: WingPlanform | None = None, torsion_inertia: float = 0.02, zeta: float = 0.02
) -> ModalROM:
    """The stand-in wing ROM (module docstring): DOFs tip:z, tip:ry, area1..6:z, area1..6:ry."""
    planform = WingPlanform() if planform is None else planform
    data = seed_data("composite_wing")
    freq = np.asarray(data["modal_test"]["frequency_hz"], float)
    omega = 2 * np.pi * np.array([freq[0], freq[2], freq[4]])
    load = np.asarray(data["static_test"]["load_n"], float)
    tip = np.asarray(data["static_test"]["displacement_mm"], float) * 1e-3
    s = planform.semi_span_m
    _, y = planform.stations()
    xi = y / s
    w = planform.schrenk_fractions()
    psi1, psi2 = cantilever_bending_shape(xi, 1), cantilever_bending_shape(xi, 2)
    # generalised loads per newton of total test load, tip-normalised shapes
    g1, g2 = w @ psi1, w @ psi2
    # fit K1 = omega1^2 M, K3 = b M^2 on eta (tip-normalised mode-1 coordinate); mode-3 share linear
    mass = 1.0
    for _ in range(20):
        eta2 = load * g2 / (omega[2] ** 2 * mass)
        eta1 = tip - eta2
        design = np.stack([eta1, eta1**3], axis=1)
        (k1, k3), *_ = np.linalg.lstsq(design, load * g1, rcond=None)
        mass = k1 / omega[0] ** 2
    b111 = k3 / mass**2
    theta = np.sin(0.5 * np.pi * xi)
    dofs = (
        ["tip:z", "tip:ry"]
        + [f"area{i}:z" for i in range(1, N_AREAS + 1)]
        + [f"area{i}:ry" for i in range(1, N_AREAS + 1)]
    )
    phi = np.zeros((len(dofs), 3))
    phi[0] = [1.0 / np.sqrt(mass), 0.0, 1.0 / np.sqrt(mass)]
    phi[1] = [0.0, 1.0 / np.sqrt(torsion_inertia), 0.0]
    phi[2 : 2 + N_AREAS, 0] = psi1 / np.sqrt(mass)
    phi[2 : 2 + N_AREAS, 2] = psi2 / np.sqrt(mass)
    phi[2 + N_AREAS :, 1] = theta / np.sqrt(torsion_inertia)
    cubic = np.zeros((3, 10))
    cubic[0, 0] = b111  # q1^3 in gamma_1 (monomial (0, 0, 0) is first)
    meta = {
        "source": "stand-in",
        "note": "synthetic wing ROM from seed 001 Tables 2-3 (cantilever shapes, Table 3 cubic fit); not identified from test data",
        "modes": ["bending 1 (Table 2 mode 1)", "torsion 1 (Table 2 mode 3)", "bending 2 (Table 2 mode 5)"],
        "bending_modal_mass_kg": float(mass),
        "torsion_modal_inertia_kg_m2": float(torsion_inertia),
        "load_area_y_m": [float(v) for v in y],
        "wing_mass_kg": float(4.0 * mass),
    }
    return ModalROM(omega, np.full(3, zeta), phi, dofs, None, cubic, meta=meta)


def static_test_loads(model: ModalROM, total_load_n, planform: WingPlanform | None = None):
    """Force vectors (n_loads, n_dof) of the static test: total load over the six areas (Schrenk shares)."""
    planform = WingPlanform() if planform is None else planform
    w = planform.schrenk_fractions()
    f = np.zeros((np.size(total_load_n), model.n_dofs))
    for i in range(N_AREAS):
        f[:, model.dof_index(f"area{i + 1}:z")] = np.asarray(total_load_n, float).reshape(-1) * w[i]
    return f
