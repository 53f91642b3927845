"""Candidate physics: extra force laws at one physical DOF, and the augmented ROM.

A modal ROM (``ModalROM``) plus a few extra physical forces f_e(y_e, v_e, a_e)
acting at named DOFs e (y, v, a: displacement, velocity, acceleration there):

    q'' + 2 zeta omega q' + omega^2 q + gamma(q) = phi^T f_in + sum_e phi_e^T f_e

Reserved law names and their parameters (SI units, force in N):

=====================  =================  =========================================
law                    parameters         force at the DOF
=====================  =================  =========================================
``none``               --                 0
``linear_stiffness``   k (N/m)            -k y
``viscous_damping``    c (N s/m)          -c v
``quadratic_stiffness`` k2 (N/m^2)        -k2 y^2
``cubic_stiffness``    k3 (N/m^3)         -k3 y^3
``coulomb_friction``   force (N)          -force sign(v)
``quadratic_damping``  c2 (N s^2/m^2)     -c2 |v| v
``bilinear_stiffness`` gap (m), k_contact -k_contact (|y| - gap)+ sign(y)
``mass_change``        m (kg)             -m a
``bouc_wen``           k (N/m), alpha,    -(alpha k y + (1 - alpha) k z), hysteretic
                       beta, gamma (1/m)  state z' = v - beta |v| z - gamma v |z|
=====================  =================  =========================================

``bouc_wen`` is the Bouc-Wen hysteretic joint with A = 1 and exponent n = 1
(fixed; z' = A v - beta |v| |z|^(n-1) z - gamma v |z|^n in general).  Its
internal state z (m) starts at 0 with the structure at rest and is integrated
with the modal state (``identification.simulate_augmented``).  Limits: at small
amplitude (beta + gamma) |y| << 1 z tracks y and the law is a linear stiffness
k; alpha = 1 is a linear stiffness k at any amplitude; on a loading branch z
saturates at z_u = 1 / (beta + gamma) (the yield displacement), so with
alpha = 0 and z_u -> 0 it is a Coulomb friction of force k z_u.  Laws with an
internal state carry ``state_rate`` (z' = state_rate(values, z, v)) and their
``force`` takes z in place of v: force(values, y, z, smoothing, dt_mass).

Smooth surrogates (needed for gradient-based fitting through a simulation):

* ``coulomb_friction``: sign(v) -> tanh(v / eps_v).  The width eps_v is
  ``smoothing`` (m/s), but never below ``force * |phi_e|^2 * dt`` (the width at
  which the regularised friction, a viscous damper force/eps_v near v = 0,
  stays inside the explicit stability limit of one step dt).  As eps_v -> 0
  the surrogate tends to the exact law pointwise for v != 0; sticking is then
  represented as a very stiff damper.
* ``bilinear_stiffness``: (|y| - gap)+ sign(y) -> eps_y softplus((|y| - gap)/eps_y)
  tanh(y / eps_y) with eps_y = ``smoothing`` (m); tends to the exact law as
  eps_y -> 0 (error <= eps_y log 2 in the penetration).
* ``smoothing = 0`` evaluates the exact non-smooth law (for plots and checks).

``mass_change`` depends on the acceleration, which the simulation resolves
exactly: (I + sum_e m_e phi_e^T phi_e) q'' = (all other forces) -- a rank-one
mass update per DOF, so no implicit iteration is needed.

File format: :func:`save_augmented` writes ``modal-rom/1`` plus the top-level
field ``extra_forces``::

    "extra_forces": [{"law": "cubic_stiffness", "dof": "s01:z",
                      "parameters": {"k3": 1.2e9}, "smoothing": 0.0}, ...]

Old readers (``rom.load_model``) keep the field in ``meta["extra_fields"]``;
:func:`load_augmented` reads it back into an :class:`AugmentedROM`.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import equinox as eqx
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from ._files import atomic_write_text
from ._io import load_model, model_to_dict
from ._model import ModalROM

EXTRA_FORCES_FIELD = "extra_forces"


def _softplus(x):
    return jnp.logaddexp(x, 0.0)


# -- the laws as plain functions: force(values, y, v, smoothing, dt_mass) ------------
# ``values`` is the parameter vector in the order of ``Law.parameters``;
# ``dt_mass`` = |phi_e|^2 dt (s/kg), only used by friction's stability floor.


def _none(p, y, v, smoothing, dt_mass):
    return jnp.zeros_like(y)


def _linear_stiffness(p, y, v, smoothing, dt_mass):
    return -p[0] * y


def _viscous_damping(p, y, v, smoothing, dt_mass):
    return -p[0] * v


def _quadratic_stiffness(p, y, v, smoothing, dt_mass):
    return -p[0] * y**2


def _cubic_stiffness(p, y, v, smoothing, dt_mass):
    return -p[0] * y**3


def _coulomb_friction(p, y, v, smoothing, dt_mass):
    force = p[0]
    eps = jnp.maximum(smoothing, jnp.abs(force) * dt_mass)
    smooth = -force * jnp.tanh(v / jnp.where(eps > 0, eps, 1.0))
    return jnp.where(eps > 0, smooth, -force * jnp.sign(v))


def _quadratic_damping(p, y, v, smoothing, dt_mass):
    return -p[0] * jnp.abs(v) * v


def _bilinear_stiffness(p, y, v, smoothing, dt_mass):
    gap, k_contact = p[0], p[1]
    exact = -k_contact * jnp.maximum(jnp.abs(y) - gap, 0.0) * jnp.sign(y)
    eps = jnp.where(smoothing > 0, smoothing, 1.0)
    smooth = -k_contact * eps * _softplus((jnp.abs(y) - gap) / eps) * jnp.tanh(y / eps)
    return jnp.where(smoothing > 0, smooth, exact)


def _mass_change(p, y, v, smoothing, dt_mass):
    return jnp.zeros_like(y)  # -m a: resolved by the simulation through added_mass


def _bouc_wen(p, y, z, smoothing, dt_mass):
    k, alpha = p[0], p[1]
    return -(alpha * k * y + (1.0 - alpha) * k * z)


def _bouc_wen_rate(p, z, v):
    """z' of the Bouc-Wen state (A = 1, n = 1)."""
    beta, gamma = p[2], p[3]
    return v - beta * jnp.abs(v) * z - gamma * v * jnp.abs(z)


@dataclass(frozen=True)
class Law:
    """A named force law: parameter names, units and the (smoothed) force."""

    name: str
    parameters: tuple[str, ...]
    units: tuple[str, ...]
    force: Callable
    description: str
    smooth: bool = True  # False: a smoothing width is used by the surrogate
    added_mass_index: int | None = None  # parameter that is an added mass (kg)
    state_rate: Callable | None = None  # internal state z: z' = state_rate(values, z, v); force takes z for v


LAWS: dict[str, Law] = {
    law.name: law
    for law in (
        Law("none", (), (), _none, "nothing missing"),
        Law("linear_stiffness", ("k",), ("N/m",), _linear_stiffness, "f = -k y"),
        Law("viscous_damping", ("c",), ("N s/m",), _viscous_damping, "f = -c v"),
        Law("quadratic_stiffness", ("k2",), ("N/m^2",), _quadratic_stiffness, "f = -k2 y^2"),
        Law("cubic_stiffness", ("k3",), ("N/m^3",), _cubic_stiffness, "f = -k3 y^3"),
        Law("coulomb_friction", ("force",), ("N",), _coulomb_friction,
            "f = -force sign(v) (surrogate tanh(v/eps_v))", smooth=False),
        Law("quadratic_damping", ("c2",), ("N s^2/m^2",), _quadratic_damping, "f = -c2 |v| v"),
        Law("bilinear_stiffness", ("gap", "k_contact"), ("m", "N/m"), _bilinear_stiffness,
            "f = -k_contact (|y| - gap)+ sign(y) (surrogate: softplus/tanh of width eps_y)", smooth=False),
        Law("mass_change", ("m",), ("kg",), _mass_change, "f = -m a", added_mass_index=0),
        Law("bouc_wen", ("k", "alpha", "beta", "gamma"), ("N/m", "-", "1/m", "1/m"), _bouc_wen,
            "f = -(alpha k y + (1 - alpha) k z), z' = v - beta |v| z - gamma v |z| (Bouc-Wen, A = 1, n = 1)",
            state_rate=_bouc_wen_rate),
    )
}


def get_law(name: str) -> Law:
    try:
        return LAWS[name]
    except KeyError:
        raise ValueError(f"unknown extra-force law {name!r}; choose one of {sorted(LAWS)}") from None


class ExtraForce(eqx.Module):
    """One extra force law at one physical DOF with named physical parameters.

    Attributes:
        law: a name from :data:`LAWS`.
        dof: the DOF where it acts (must be one of the model's DOFs).
        values: parameter values in the order of ``LAWS[law].parameters`` (SI).
        smoothing: surrogate width (m/s for friction, m for the clearance),
            0 for the exact non-smooth law; ignored by smooth laws.
    """

    law: str = eqx.field(static=True)
    dof: str = eqx.field(static=True)
    values: Float[Array, " p"]
    smoothing: float = eqx.field(static=True, default=0.0)

    def __init__(self, law, dof, values=None, smoothing=0.0, **parameters):
        spec = get_law(law)
        if not isinstance(dof, str):
            raise TypeError(f"dof must be a DOF-name string, got {dof!r}")
        if values is None:
            missing = [p for p in spec.parameters if p not in parameters]
            extra = sorted(set(parameters) - set(spec.parameters))
            if missing or extra:
                raise ValueError(
                    f"law {law!r} takes parameters {list(spec.parameters)}; missing {missing}, unknown {extra}"
                )
            values = [parameters[p] for p in spec.parameters]
        elif parameters:
            raise TypeError("pass either values=[...] or named parameters, not both")
        self.law = law
        self.dof = dof
        self.values = jnp.asarray(values, dtype=jnp.float64).reshape(len(spec.parameters))
        self.smoothing = float(smoothing)

    @property
    def spec(self) -> Law:
        return get_law(self.law)

    @property
    def parameters(self) -> dict[str, float]:
        return {k: float(v) for k, v in zip(self.spec.parameters, np.asarray(self.values))}

    def force(self, y, v, dt_mass=0.0):
        """Force (N) at the DOF, without the -m a part of ``mass_change``.

        For a law with an internal state (``spec.state_rate``, e.g. ``bouc_wen``) pass
        that state z in place of v.
        """
        return self.spec.force(self.values, y, v, self.smoothing, dt_mass)

    @property
    def hysteretic(self) -> bool:
        """True for a law with an internal state (integrated with the modal state)."""
        return self.spec.state_rate is not None

    @property
    def added_mass(self):
        i = self.spec.added_mass_index
        return jnp.zeros((), self.values.dtype) if i is None else self.values[i]

    def to_dict(self) -> dict:
        return {"law": self.law, "dof": self.dof, "parameters": self.parameters, "smoothing": self.smoothing}

    @classmethod
    def from_dict(cls, data: dict, source: str = "extra_forces") -> "ExtraForce":
        if not isinstance(data, dict) or "law" not in data or "dof" not in data:
            raise ValueError(f"{source}: each extra force needs 'law', 'dof' and 'parameters', got {data!r}")
        return cls(data["law"], data["dof"], smoothing=float(data.get("smoothing", 0.0)),
                   **dict(data.get("parameters") or {}))


class AugmentedROM(eqx.Module):
    """A modal ROM with extra physical force laws at named DOFs."""

    model: ModalROM
    extra_forces: tuple[ExtraForce, ...] = ()

    def __init__(self, model: ModalROM, extra_forces=()):
        if not isinstance(model, ModalROM):
            raise TypeError(f"model must be a rom.ModalROM, got {type(model).__name__}")
        extra_forces = tuple(extra_forces)
        for e in extra_forces:
            if not isinstance(e, ExtraForce):
                raise TypeError(f"extra_forces must hold rom.ExtraForce objects, got {type(e).__name__}")
            if e.dof not in model.dofs:
                raise ValueError(
                    f"extra force {e.law!r} acts at DOF {e.dof!r}, not one of the model's {list(model.dofs)}"
                )
        self.model = model
        self.extra_forces = tuple(e for e in extra_forces if e.law != "none")

    @property
    def dofs(self):
        return self.model.dofs

    def phi_rows(self) -> Float[Array, "e l"]:
        """Mode-shape rows phi_e at the DOFs of the extra forces."""
        if not self.extra_forces:
            return jnp.zeros((0, self.model.n_modes), self.model.phi.dtype)
        return jnp.stack([self.model.phi[self.model.dof_index(e.dof)] for e in self.extra_forces])

    def to_dict(self) -> dict:
        out = model_to_dict(self.model)
        out[EXTRA_FORCES_FIELD] = [e.to_dict() for e in self.extra_forces]
        return out

    def describe(self) -> str:
        if not self.extra_forces:
            return "no extra forces"
        parts = []
        for e in self.extra_forces:
            ps = ", ".join(f"{k}={v:.4g}" for k, v in e.parameters.items())
            parts.append(f"{e.law} at {e.dof} ({ps})")
        return "; ".join(parts)


def augmented_from_dict(data: dict, source: str = "model") -> AugmentedROM:
    from ._io import model_from_dict

    model = model_from_dict(data, source)
    return _split(model, source)


def _split(model: ModalROM, source: str) -> AugmentedROM:
    meta = model.meta
    extra = dict(meta.get("extra_fields") or {})
    entries = extra.pop(EXTRA_FORCES_FIELD, [])
    if not isinstance(entries, list):
        raise ValueError(f"{source}: {EXTRA_FORCES_FIELD!r} must be a list of extra-force objects")
    forces = [ExtraForce.from_dict(d, f"{source}: {EXTRA_FORCES_FIELD}[{i}]") for i, d in enumerate(entries)]
    if extra:
        meta["extra_fields"] = extra
    else:
        meta.pop("extra_fields", None)
    base = ModalROM(model.omega, model.zeta, model.phi, model.dofs, model.quadratic, model.cubic, meta)
    return AugmentedROM(base, forces)


def save_augmented(path, augmented: AugmentedROM, overwrite: bool = False) -> Path:
    """Write ``modal-rom/1`` JSON with the documented top-level ``extra_forces`` field."""
    if isinstance(augmented, ModalROM):
        augmented = AugmentedROM(augmented)
    return atomic_write_text(path, json.dumps(augmented.to_dict(), indent=1) + "\n", overwrite)


def load_augmented(path) -> AugmentedROM:
    """Read ``modal-rom/1`` JSON; its ``extra_forces`` field (if any) becomes ExtraForce objects."""
    return _split(load_model(path), str(path))
