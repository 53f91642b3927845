"""The nonlinear modal reduced-order model (seed eqs. 5, 15, 22).

    q'' + 2 zeta omega q' + omega^2 q + gamma(q) = phi^T f,    y = phi q

q: modal coordinates (mass-normalised, kg^0.5 m), f: physical forces (N) at the
named DOFs, y: physical displacements (m).  ``phi`` holds mass-normalised mode
shapes (1/sqrt(kg)) at those DOFs only; the ROM never needs the full mesh.
"""

from __future__ import annotations

import json
from typing import Any, Optional

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax.core import Tracer
from jaxtyping import Array, Float

from integrators._config import warn_if_float64_disabled

from . import _polynomial as poly


def _concrete(x) -> bool:
    return x is not None and not isinstance(x, Tracer)


def _check_finite(name, x):
    if _concrete(x) and not bool(np.all(np.isfinite(np.asarray(x)))):
        raise ValueError(f"{name} contains NaN or inf")


class ModalROM(eqx.Module):
    """Nonlinear modal ROM with general (papers') quadratic/cubic modal stiffness.

    Attributes:
        omega: natural frequencies, rad/s, shape (l,), > 0.
        zeta: damping ratios, shape (l,), 0 <= zeta < 1.
        phi: mass-normalised mode shapes at ``dofs``, shape (n_dof, l).
        dofs: names of the physical DOFs (rows of phi).
        quadratic: a^r_jk, shape (m, m(m+1)/2), or None.
        cubic: b^r_jkm, shape (m, m(m+1)(m+2)/6), or None.

    Usually m = l.  With m < l the polynomial acts on (and depends on) the
    first m modes only and the higher modes stay linear -- the usual case of a
    ROM that keeps many stiff linear modes for accuracy but has static-test
    data for the nonlinearity of a few.
        meta_json: free metadata as a JSON string (see :attr:`meta`).
    """

    omega: Float[Array, " l"]
    zeta: Float[Array, " l"]
    phi: Float[Array, "n l"]
    dofs: tuple[str, ...] = eqx.field(static=True)
    quadratic: Optional[Float[Array, "l nq"]] = None
    cubic: Optional[Float[Array, "l nc"]] = None
    meta_json: str = eqx.field(static=True, default="{}")

    def __init__(self, omega, zeta, phi, dofs, quadratic=None, cubic=None, meta=None, dtype=None):
        if dtype is None:
            # The default is float64; without jax_enable_x64 say so once (with the fix) instead of rounding silently.
            dtype = jnp.float32 if warn_if_float64_disabled("ModalROM") else jnp.float64
        self.omega = jnp.asarray(omega, dtype).reshape(-1) if np.ndim(omega) <= 1 else jnp.asarray(omega, dtype)
        self.zeta = jnp.asarray(zeta, dtype)
        self.phi = jnp.asarray(phi, dtype)
        if isinstance(dofs, str) or not all(isinstance(d, str) for d in dofs):
            raise TypeError(f"dofs must be a sequence of DOF-name strings, got {dofs!r}")
        self.dofs = tuple(dofs)
        self.quadratic = None if quadratic is None else jnp.asarray(quadratic, dtype)
        self.cubic = None if cubic is None else jnp.asarray(cubic, dtype)
        if isinstance(meta, str):
            meta = json.loads(meta)
        self.meta_json = json.dumps(meta or {}, sort_keys=True)

    def __check_init__(self):
        l = self.omega.shape[0] if self.omega.ndim == 1 else None
        if self.omega.ndim != 1 or l == 0:
            raise ValueError(f"omega must be a 1-D array of natural frequencies (rad/s), got shape {self.omega.shape}")
        assert l is not None  # omega is 1-D
        if self.zeta.shape != (l,):
            raise ValueError(f"zeta must have shape ({l},) like omega, got {self.zeta.shape}")
        if self.phi.ndim != 2 or self.phi.shape[1] != l:
            raise ValueError(f"phi must have shape (n_dof, {l}) (one column per mode), got {self.phi.shape}")
        if len(self.dofs) != self.phi.shape[0]:
            raise ValueError(f"dofs names {len(self.dofs)} DOFs but phi has {self.phi.shape[0]} rows")
        if len(set(self.dofs)) != len(self.dofs):
            raise ValueError(f"dofs must be unique, got {self.dofs}")
        for name, x in (("omega", self.omega), ("zeta", self.zeta), ("phi", self.phi),
                        ("quadratic", self.quadratic), ("cubic", self.cubic)):
            _check_finite(name, x)
        if _concrete(self.omega) and not bool(np.all(np.asarray(self.omega) > 0)):
            raise ValueError(f"omega must be > 0 rad/s for every mode, got {np.asarray(self.omega)}")
        if _concrete(self.zeta):
            z = np.asarray(self.zeta)
            if np.any(z < 0):
                raise ValueError(f"zeta must be >= 0, got {z}")
            if np.any(z >= 1):
                raise ValueError(
                    f"zeta must be < 1 (underdamped modes; the closed-form transition matrix of "
                    f"seed eq. 28 needs omega_D > 0), got {z}"
                )
        m = self.n_nonlinear
        if m > l:
            raise ValueError(f"quadratic/cubic act on {m} modes but the model has only {l}")
        if self.quadratic is not None and self.quadratic.shape != (m, poly.n_quadratic(m)):
            raise ValueError(
                f"quadratic must have shape (m, m(m+1)/2) (m <= {l} nonlinear modes; monomials q_j q_k, j<=k), "
                f"e.g. ({l}, {poly.n_quadratic(l)}); got {self.quadratic.shape}"
            )
        if self.cubic is not None and self.cubic.shape != (m, poly.n_cubic(m)):
            raise ValueError(
                f"cubic must have shape (m, m(m+1)(m+2)/6) (m <= {l} nonlinear modes, the same m as quadratic; "
                f"monomials q_j q_k q_m, j<=k<=m), e.g. ({l}, {poly.n_cubic(l)}); got {self.cubic.shape}"
            )

    # -- construction -------------------------------------------------------
    @classmethod
    def from_potential(cls, omega, zeta, phi, dofs, cubic_potential=None, quartic_potential=None,
                       meta=None, dtype=None):
        """Conservative ROM: gamma = grad U with U cubic + quartic in q.

        ``cubic_potential`` has l(l+1)(l+2)/6 coefficients c_jkm (j<=k<=m),
        ``quartic_potential`` l(l+1)(l+2)(l+3)/24 coefficients d_jkmn.  Use this
        form when the ROM must not create energy (long free vibration, energy
        balances, extrapolation beyond the static test); the general form has
        more freedom and is what the papers fit.
        """
        l = int(np.size(omega))
        c = None if cubic_potential is None else jnp.asarray(cubic_potential)
        d = None if quartic_potential is None else jnp.asarray(quartic_potential)
        if c is not None and c.shape != (poly.n_cubic(l),):
            raise ValueError(f"cubic_potential must have shape ({poly.n_cubic(l)},), got {c.shape}")
        if d is not None and d.shape != (poly.n_quartic(l),):
            raise ValueError(f"quartic_potential must have shape ({poly.n_quartic(l)},), got {d.shape}")
        a, b = poly.potential_coefficients_to_general(c, d, l)
        meta = dict(meta or {})
        meta["parameterisation"] = "potential"
        return cls(omega, zeta, phi, dofs, a, b, meta=meta, dtype=dtype)

    # -- properties ---------------------------------------------------------
    @property
    def n_modes(self) -> int:
        return self.omega.shape[0]

    @property
    def n_dofs(self) -> int:
        return len(self.dofs)

    @property
    def meta(self) -> dict[str, Any]:
        return json.loads(self.meta_json)

    @property
    def is_linear(self) -> bool:
        return self.quadratic is None and self.cubic is None

    @property
    def n_nonlinear(self) -> int:
        """Number m of leading modes the polynomial acts on (0 if linear)."""
        for coef in (self.quadratic, self.cubic):
            if coef is not None:
                return int(coef.shape[0]) if coef.ndim == 2 else -1
        return 0

    @property
    def frequencies_hz(self):
        return self.omega / (2 * jnp.pi)

    def dof_index(self, dof: str) -> int:
        try:
            return self.dofs.index(dof)
        except ValueError:
            raise ValueError(f"unknown DOF {dof!r}; the model has {list(self.dofs)}") from None

    # -- physics ------------------------------------------------------------
    def gamma(self, q: Float[Array, " l *batch"]) -> Float[Array, " l *batch"]:
        """Nonlinear modal restoring force gamma(q) (seed eq. 15).

        q has the mode axis first; trailing axes (if any) are cases.
        """
        m = self.n_nonlinear
        out = poly.gamma_first(self.quadratic, self.cubic, q[:m])
        return jnp.zeros_like(q).at[:m].set(out) if m < q.shape[0] else out

    def gamma_jacobian(self, q: Float[Array, " l *batch"]) -> Float[Array, "l l *batch"]:
        """d gamma / d q in closed form (product rule over the monomials)."""
        m = self.n_nonlinear
        jac = poly.gamma_jacobian_first(self.quadratic, self.cubic, q[:m])
        if m < q.shape[0]:
            l = q.shape[0]
            jac = jnp.zeros((l, l) + q.shape[1:], q.dtype).at[:m, :m].set(jac)
        return jac

    def jacobian_tensors(self):
        """Symmetric derivative tensors of the m nonlinear modes (see rom._polynomial)."""
        return poly.jacobian_tensors(self.quadratic, self.cubic, self.n_nonlinear)

    def static_force(self, q):
        """Modal force needed to hold q statically: omega^2 q + gamma(q)."""
        return self.omega**2 * q + self.gamma(q)

    def modal_load(self, f: Float[Array, "... n"]) -> Float[Array, "... l"]:
        """phi^T f for physical forces f at the DOFs (last axis)."""
        return f @ self.phi

    def displacement(self, q: Float[Array, "... l"]) -> Float[Array, "... n"]:
        """y = phi q at the DOFs."""
        return q @ self.phi.T

    # -- variants -----------------------------------------------------------
    def linear(self) -> "ModalROM":
        """The same model with gamma = 0."""
        return ModalROM(self.omega, self.zeta, self.phi, self.dofs, None, None, self.meta, self.omega.dtype)

    def astype(self, dtype) -> "ModalROM":
        """A copy in another floating dtype (float32 is an explicit choice)."""
        return jax.tree.map(lambda x: x.astype(dtype) if eqx.is_inexact_array(x) else x, self)

    def with_meta(self, **updates) -> "ModalROM":
        meta = self.meta
        meta.update(updates)
        return ModalROM(self.omega, self.zeta, self.phi, self.dofs, self.quadratic, self.cubic, meta,
                        self.omega.dtype)
