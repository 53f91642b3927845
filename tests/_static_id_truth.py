"""Synthetic ROMs with known quadratic/cubic stiffness for the static-identification tests (synthetic)."""

import numpy as np

import identification
import rom

DOFS = ("p1:z", "p2:z", "p3:z")


def true_rom(conservative: bool = False, seed: int = 0):
    """Two modes, three DOFs; nonlinear force ~10-20 % of the linear one at q ~ 0.1 (synthetic)."""
    rng = np.random.default_rng(seed)
    l = 2
    omega = 2 * np.pi * np.array([10.0, 25.0])
    phi = np.array([[1.0, 0.5], [0.6, -0.8], [0.3, 1.0]])
    if conservative:
        c = rng.standard_normal(rom.n_cubic(l)) * 0.05 * omega[0] ** 2 / 0.1
        d = rng.standard_normal(rom.n_quartic(l)) * 0.05 * omega[0] ** 2 / 0.1**2
        return rom.ModalROM.from_potential(omega, [0.02, 0.02], phi, DOFS, c, d), (c, d)
    a = rng.standard_normal((l, rom.n_quadratic(l))) * 0.25 * omega[:, None] ** 2 / 0.1
    b = rng.standard_normal((l, rom.n_cubic(l))) * 0.25 * omega[:, None] ** 2 / 0.1**2
    return rom.ModalROM(omega, [0.02, 0.02], phi, DOFS, a, b), (a, b)


def load_cases(scale=400.0, n=4):
    """Three load directions, each ramped from -scale to +scale (n steps per side, no zero step)."""
    amps = np.concatenate([np.linspace(-1, -1 / n, n), np.linspace(1 / n, 1, n)]) * scale
    dirs = [np.array([1.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0]), np.array([0.3, -0.5, 1.0])]
    return np.concatenate([np.outer(amps, d) for d in dirs])


def synthetic_test(model, forces, measured=DOFS, noise=0.0, seed=1):
    q = np.asarray(identification.solve_static(model, forces))
    y = q @ np.asarray(model.phi).T
    if noise:
        y = y + noise * np.random.default_rng(seed).standard_normal(y.shape)
    loads = {d: forces[:, i] for i, d in enumerate(model.dofs)}
    disp = {d: y[:, model.dof_index(d)] for d in measured}
    return identification.StaticTest(loads, disp, label="synthetic test (known coefficients)")
