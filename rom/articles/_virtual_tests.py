"""A virtual test article: a calibrated FE beam model that plays the part of the real part.

STAND-IN: everything a ``VirtualArticle`` returns (FRFs, static tests, time
responses, ROMs) is synthetic data from a finite-element model calibrated to
the papers' published frequency and static tables; it is not measured data.

Named DOFs ("wheel:z", "tip:ry", "p03:z", ...) are points of the structure and
one component each (x, y, z translations or rx, ry, rz rotations, global axes).
A point either sits on a beam node (then ``dof_index`` gives its index in the
free DOF vector u) or is rigidly offset from one (sensors on the wing's upper
surface at the leading/trailing edge): its displacement is exact in the
nonlinear outputs, u + (R(c) - I) d, and linearised (u + c x d) in
modal ROMs, FRFs and as a load point.  Rotation entries of u are Cayley
parameters (= rotation vector to 2nd order); ``displacement_at`` and
``static_test`` report exact rotation-vector components for rx, ry, rz.
"""

from __future__ import annotations

import json
import numbers
import warnings
from typing import NamedTuple, Optional

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from .._frf import FRFData
from .._model import ModalROM
from ._beam import BeamModel, natural_modes, newmark, rotation_matrix, rotation_vector, solve_static

_COMPONENTS = ("x", "y", "z", "rx", "ry", "rz")
_AXES = {"x": 0, "y": 1, "z": 2}


class NamedPoint(NamedTuple):
    node: int
    offset: tuple[float, float, float]  # global, reference configuration (m)


class FullOrderResponse(NamedTuple):
    """Clamped full-order nonlinear response (stand-in "truth")."""

    t: np.ndarray  # (T,) s
    y: np.ndarray  # (T, n_out) at ``dofs`` (m or rad)
    dofs: tuple[str, ...]
    u: np.ndarray  # (T, n_free) all free DOFs
    converged: np.ndarray  # (T,) Newton converged per step
    iterations: np.ndarray  # (T,)


def _split(name: str) -> tuple[str, str]:
    if not isinstance(name, str) or ":" not in name:
        raise ValueError(f"DOF names look like 'point:component' (component in {_COMPONENTS}), got {name!r}")
    point, comp = name.rsplit(":", 1)
    if comp not in _COMPONENTS:
        raise ValueError(f"DOF {name!r}: component must be one of {_COMPONENTS}")
    return point, comp


class VirtualArticle(eqx.Module):
    """Synthetic stand-in of a tested part: FE beam model + named measurement points.

    Attributes:
        name: "landing_gear" or "composite_wing".
        model: the co-rotational beam model (free DOFs u, node 0 clamped).
        points: named points, name -> (node, offset).
        published_json: the seed's published tables (see :attr:`published`).
        meta_json: calibration parameters and notes.
    """

    name: str = eqx.field(static=True)
    model: BeamModel
    point_names: tuple[str, ...] = eqx.field(static=True)
    point_nodes: tuple[int, ...] = eqx.field(static=True)
    point_offsets: tuple[tuple[float, float, float], ...] = eqx.field(static=True)
    published_json: str = eqx.field(static=True, default="{}")
    meta_json: str = eqx.field(static=True, default="{}")
    component_set: tuple[str, ...] = eqx.field(static=True, default=_COMPONENTS)

    # -- naming ---------------------------------------------------------------
    @property
    def published(self) -> dict:
        return json.loads(self.published_json)

    @property
    def meta(self) -> dict:
        return json.loads(self.meta_json)

    @property
    def label(self) -> str:
        return f"virtual {self.name} (synthetic stand-in FE model, not measured)"

    @property
    def dof_names(self) -> tuple[str, ...]:
        out = []
        for p, off in zip(self.point_names, self.point_offsets):
            comps = self.component_set if not any(off) else ("x", "y", "z")
            out += [f"{p}:{c}" for c in comps]
        return tuple(out)

    @property
    def n_free(self) -> int:
        return self.model.n_free

    def _point(self, name: str):
        point, comp = _split(name)
        if point not in self.point_names:
            raise ValueError(
                f"unknown point {point!r} in DOF {name!r}; {self.name} has points {list(self.point_names)}"
            )
        k = self.point_names.index(point)
        return self.point_nodes[k], np.asarray(self.point_offsets[k], float), comp

    def dof_index(self, name: str) -> int:
        """Index of a nodal named DOF in the free vector u (offset points have none: use dof_vector)."""
        node, off, comp = self._point(name)
        if np.any(off != 0):
            raise ValueError(f"{name!r} is a point offset from the beam axis; use dof_vector({name!r}) instead")
        return 6 * (node - 1) + _COMPONENTS.index(comp)

    def dof_vector(self, name: str) -> np.ndarray:
        """Linearised observation row c (n_free,): y = c @ u; also the load pattern of a unit force there."""
        node, off, comp = self._point(name)
        c = np.zeros(self.n_free)
        j = _COMPONENTS.index(comp)
        c[6 * (node - 1) + j] = 1.0
        if np.any(off != 0):
            if j >= 3:
                raise ValueError(f"{name!r}: offset points report translations only")
            # (psi x d)_j = sum_k psi_k (e_k x d)_j
            for k in range(3):
                c[6 * (node - 1) + 3 + k] = np.cross(np.eye(3)[k], off)[j]
        return c

    def observation_matrix(self, dofs) -> np.ndarray:
        dofs = self._check_dofs(dofs, "dofs")
        return np.stack([self.dof_vector(d) for d in dofs])

    def _check_dofs(self, dofs, argname):
        if isinstance(dofs, str) or not all(isinstance(d, str) for d in dofs) or len(dofs) == 0:
            raise TypeError(f"{argname} must be a non-empty sequence of DOF names like 'wheel:z', got {dofs!r}")
        for d in dofs:
            self._point(d)
        if len(set(dofs)) != len(dofs):
            raise ValueError(f"{argname} must be unique, got {list(dofs)}")
        return tuple(dofs)

    def displacement_at(self, u: Float[Array, " n"], dofs) -> Float[Array, " k"]:
        """Exact (nonlinear) displacement / rotation-vector component at named DOFs for a state u."""
        dofs = self._check_dofs(dofs, "dofs")
        full = jnp.concatenate([jnp.zeros(6, u.dtype), u]).reshape(self.model.n_nodes, 6)
        out = []
        for d in dofs:
            node, off, comp = self._point(d)
            j = _COMPONENTS.index(comp)
            val = full[node, j] if j < 3 else rotation_vector(full[node, 3:])[j - 3]
            if np.any(off != 0):
                val = val + ((rotation_matrix(full[node, 3:]) - jnp.eye(3)) @ jnp.asarray(off))[j]
            out.append(val)
        return jnp.stack(out)

    # -- full-order access -----------------------------------------------------
    def mass_matrix(self):
        return _mass_jit(self.model)

    def internal_force(self, u):
        return self.model.internal_force(u)

    def tangent_stiffness(self, u):
        return self.model.tangent_stiffness(u)

    def strain_energy(self, u):
        return self.model.strain_energy(u)

    def rigid_translation(self, axis: str):
        if axis not in _AXES:
            raise ValueError(f"axis must be 'x', 'y' or 'z', got {axis!r}")
        return self.model.rigid_translation(_AXES[axis])

    def modes(self, n_modes: int):
        """(omega rad/s (n,), mass-normalised phi (n_free, n)) of the linearised FE model."""
        if not isinstance(n_modes, (int, np.integer)) or not 1 <= n_modes <= self.n_free:
            raise ValueError(f"n_modes must be an integer in 1..{self.n_free}, got {n_modes!r}")
        # All modes from one compiled eigen-solution per mesh, sliced: a compile per distinct n_modes
        # (frequencies_hz(8), modal_rom(4), modal_test -> all, ...) cost seconds each.
        omega, phi = _natural_modes_jit(self.model, self.n_free)
        return omega[:n_modes], phi[:, :n_modes]

    def frequencies_hz(self, n: int) -> np.ndarray:
        return np.asarray(self.modes(n)[0]) / (2 * np.pi)

    def damping_matrix(self, zeta: float = 0.02, n_modes: Optional[int] = None):
        """Modal damping C = M Phi diag(2 zeta omega) Phi^T M over the first n_modes (default: all)."""
        _check_zeta(zeta)
        omega, phi = self.modes(self.n_free if n_modes is None else n_modes)
        mp = _mass_jit(self.model) @ phi
        return (mp * (2 * zeta * omega)) @ mp.T

    # -- virtual tests -----------------------------------------------------------
    def modal_rom(self, n_modes: int, dofs, zeta: float = 0.02) -> ModalROM:
        """Linear ROM with the exact FE modes (mass-normalised) at the named DOFs (ground truth)."""
        dofs = self._check_dofs(dofs, "dofs")
        _check_zeta(zeta)
        omega, phi = self.modes(n_modes)
        rows = self.observation_matrix(dofs) @ np.asarray(phi)
        return ModalROM(omega, np.full(n_modes, zeta), rows, dofs,
                        meta={"source": self.label, "kind": "exact FE modes (stand-in ground truth)"})

    def modal_test(self, outputs, inputs, fmax: float, df: float, noise: float = 0.01, zeta: float = 0.02,
                   seed: int = 0) -> FRFData:
        """Synthetic receptance FRFs H[o, i, f] (m/N) on freq = df, 2 df, ..., <= fmax (Hz).

        Modal superposition of *all* FE modes with modal damping zeta.  Noise:
        multiplicative complex Gaussian, H (1 + noise (e1 + i e2)/sqrt 2) with
        e ~ N(0, 1) per line, i.e. ``noise`` is the relative standard deviation
        of the FRF magnitude level (0.01 = 1 %).
        """
        outputs = self._check_dofs(outputs, "outputs")
        inputs = self._check_dofs(inputs, "inputs")
        _check_zeta(zeta)
        if not (np.isfinite(fmax) and np.isfinite(df) and df > 0 and fmax > df):
            raise ValueError(f"need 0 < df < fmax (Hz), got df={df}, fmax={fmax}")
        if not (np.isfinite(noise) and noise >= 0):
            raise ValueError(f"noise must be a finite fraction >= 0, got {noise}")
        freq = np.arange(1, int(np.floor(fmax / df + 1e-9)) + 1) * df
        omega, phi = (np.asarray(a) for a in self.modes(self.n_free))
        po = self.observation_matrix(outputs) @ phi
        pi = self.observation_matrix(inputs) @ phi
        w = 2 * np.pi * freq
        den = omega[:, None] ** 2 - w[None, :] ** 2 + 2j * zeta * omega[:, None] * w[None, :]
        h = np.einsum("or,ir,rf->oif", po, pi, 1.0 / den)
        rng = np.random.default_rng(seed)
        eps = (rng.standard_normal(h.shape) + 1j * rng.standard_normal(h.shape)) / np.sqrt(2)
        return FRFData(freq, h * (1 + noise * eps), outputs, inputs, "receptance")

    def load_vector(self, loads: dict, n_steps: Optional[int] = None) -> np.ndarray:
        """(n_steps, n_free) nodal load vectors from {dof: array (n_steps,) N or N m}."""
        if not isinstance(loads, dict) or not loads:
            raise TypeError("loads must be a non-empty dict {dof name: array of load values (N)}")
        arrays = {}
        for d, v in loads.items():
            v = np.atleast_1d(np.asarray(v, float))
            if v.ndim != 1 or not np.all(np.isfinite(v)):
                raise ValueError(f"loads[{d!r}] must be a finite 1-D array of load steps, got shape {v.shape}")
            arrays[d] = v
        lengths = {len(v) for v in arrays.values()}
        if len(lengths) != 1:
            raise ValueError(f"all load arrays must have the same number of steps, got lengths {sorted(lengths)}")
        c = self.observation_matrix(tuple(arrays))
        return np.stack(list(arrays.values()), axis=1) @ c

    def static_solution(self, loads: dict, substeps: int = 2):
        """Full-order nonlinear static solution: (StaticSolution of u, load matrix)."""
        f = self.load_vector(loads)
        return _solve_static_jit(self.model, jnp.asarray(f), substeps), f

    def static_test(self, loads: dict, substeps: int = 2) -> dict:
        """Synthetic nonlinear static test: {dof: displacement (n_steps,) m} at every named DOF.

        Newton with load stepping (``substeps`` increments between given steps,
        retried with 4x more on failure).  Raises RuntimeError naming the steps
        that did not converge.
        """
        sol, _ = self.static_solution(loads, substeps)
        if not bool(np.all(sol.converged)):
            sol, _ = self.static_solution(loads, 4 * substeps)
        if not bool(np.all(sol.converged)):
            bad = np.flatnonzero(~np.asarray(sol.converged))
            raise RuntimeError(
                f"{self.name}: static Newton did not converge at load steps {bad.tolist()} "
                f"(residual {np.asarray(sol.residual)[bad]}, iterations {np.asarray(sol.iterations)[bad]})"
            )
        y = np.asarray(jax.vmap(lambda u: self.displacement_at(u, self.dof_names))(sol.u))
        return {d: y[:, k] for k, d in enumerate(self.dof_names)}

    def full_order_response(self, forces, dt: float, dofs, zeta: float = 0.02, outputs=None,
                            base_acceleration: Optional[dict] = None, n_damped_modes: Optional[int] = None
                            ) -> FullOrderResponse:
        """Clamped full-order nonlinear time response (Newmark average acceleration + Newton).

        forces (T, len(dofs)) N at the named ``dofs``, sampled every dt, from
        rest.  ``base_acceleration`` {"x"|"y"|"z": (T,) m/s^2} adds the inertia
        load -M r a of a moving clamp (responses are relative to the clamp).
        """
        dofs = self._check_dofs(dofs, "dofs")
        outputs = dofs if outputs is None else self._check_dofs(outputs, "outputs")
        forces = np.asarray(forces, float)
        if forces.ndim != 2 or forces.shape[1] != len(dofs) or forces.shape[0] < 2:
            raise ValueError(f"forces must have shape (T >= 2, {len(dofs)}) matching dofs, got {forces.shape}")
        if not np.all(np.isfinite(forces)):
            raise ValueError("forces contains NaN or inf")
        if not (np.isfinite(dt) and dt > 0):
            raise ValueError(f"dt must be > 0 s, got {dt}")
        f = forces @ self.observation_matrix(dofs)
        m = np.asarray(self.mass_matrix())
        for axis, acc in (base_acceleration or {}).items():
            acc = np.asarray(acc, float)
            if acc.shape != (forces.shape[0],):
                raise ValueError(f"base_acceleration[{axis!r}] must have shape ({forces.shape[0]},), got {acc.shape}")
            f = f - np.outer(acc, m @ np.asarray(self.rigid_translation(axis)))
        c = self.damping_matrix(zeta, n_damped_modes)
        sol = _newmark_jit(self.model, c, jnp.asarray(f), float(dt))
        y = np.asarray(jax.vmap(lambda u: self.displacement_at(u, outputs))(sol.u))
        conv = np.asarray(sol.converged)
        if not conv.all():
            warnings.warn(f"{self.name}: full-order Newton failed at {int((~conv).sum())} time steps "
                          f"(first at t = {np.flatnonzero(~conv)[0] * dt:.4g} s)", RuntimeWarning, stacklevel=2)
        return FullOrderResponse(np.arange(forces.shape[0]) * dt, y, outputs, np.asarray(sol.u), conv,
                                 np.asarray(sol.iterations))

    def step_rom(self, n_modes: int, dofs, zeta: float = 0.02, **kwargs) -> ModalROM:
        """STEP (Muravyov-Rizzi enforced modal displacements) quadratic + cubic ROM; see ``_step.py``."""
        from ._step import step_rom

        return step_rom(self, n_modes, dofs, zeta, **kwargs)


def _check_zeta(zeta):
    if not (isinstance(zeta, numbers.Real) and 0 <= float(zeta) < 1):
        raise ValueError(f"zeta must be a scalar damping ratio in [0, 1), got {zeta!r}")


_solve_static_jit = jax.jit(solve_static, static_argnums=2)
_newmark_jit = jax.jit(newmark)
_natural_modes_jit = jax.jit(natural_modes, static_argnums=1)
_mass_jit = jax.jit(lambda model: model.mass_matrix())
