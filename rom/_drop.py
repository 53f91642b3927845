"""Landing-gear drop impact with a nonlinear modal ROM (seed 000 section 4, Tables 3-4).

Assembly
--------
The rig lets the equivalent mass M move vertically only (global Z up, Z = 0 and
time 0 at touchdown).  The gear ROM was identified clamped at the fuselage
junction, so it is carried by the moving mass: its physical displacement is
u = r_Z Z + Phi q with r_Z the rigid translation of the whole gear along the
global vertical.  With the gear mass matrix M_g, the wheel (mass m_w, inertias
I_xx = I_yy, I_zz) at the wheel junction and the tire force at the wheel,
Lagrange's equations in x = [Z, q] are

    M_tot Z'' + L . q''                           = -M_tot g + F_n (+ lift)
    L Z''     + A q'' + 2 zeta omega q' + omega^2 q + gamma(q)
                                                  = -g L + w_Z F_n + w_Y F_lat

    M_tot = M + m_g + m_w,   L = Gamma_Z + m_w w_Z,   Gamma_Z = Phi^T M_g r_Z,
    A = I + m_w (phi_x phi_x^T + phi_y phi_y^T + phi_z phi_z^T)
          + I_xx (phi_rx phi_rx^T + phi_ry phi_ry^T) + I_zz phi_rz phi_rz^T.

This is the base-excitation form q'' + 2 zeta w q' + w^2 q + gamma = phi^T f -
Gamma Z'' (divide out the rigid motion) with the wheel's inertia and the
reaction on the mass written out.  The modal participation factors Gamma =
Phi_full^T M_g r and the gear mass m_g = r^T M_g r need the full mode shapes,
which a test-based ROM does not have at the named DOFs only: they travel in
``model.meta["participation_z"]`` (and optional ``participation_x``) and
``model.meta["gear_mass_kg"]`` (from a virtual article: :func:`participation_from_article`).
Without them the gear's inertia relative to the base is neglected (Gamma = 0,
m_g = 0; warned): the mass and the wheel still carry the load.

Attitude (case C, "AOA" of Table 4) pitches the gear about the lateral axis by
theta: the global vertical in gear axes is cos(theta) e_z + sin(theta) e_x, so
w_Z = cos(theta) phi_z + sin(theta) phi_x (vertical wheel motion relative to
the mass), w_X = cos(theta) phi_x - sin(theta) phi_z, w_Y = phi_y, Gamma_Z =
cos(theta) Gamma_z + sin(theta) Gamma_x.  A model without ``wheel:x`` has
phi_x = 0: the longitudinal component of the ground load then does no work on
the ROM (recorded in the result's notes).

Tire: penetration tau = -(Z + w_Z . q) (the wheel touches at Z = 0, q = 0: the
gear is undeformed in free fall), F_n, F_lat from :class:`rom.Tire` with the
lateral sliding velocity w_Y . q' and longitudinal velocity V + w_X . q'.

Optional CS-23 rules (off by default, like the paper): ``DropCase.lift_factor``
L applies a wing-lift force L M g on the mass from touchdown (CS-23.473
allows L <= 2/3); ``DropSettings.effective_mass_rule`` instead runs the drop
with the effective mass W_e = M (h + (1 - L) d) / (h + d) of CS-23.725(b)
(d = total deflection from a first run) and no lift force, and reports the
limit load factor n = n_j W_e / M + L.

Extra force laws (:class:`rom.ExtraForce`, e.g. a bump stop that
:func:`identification.diagnose` found) act on the modal equations at their DOFs,
phi_e f_e(phi_e . q, phi_e . q'); ``mass_change`` adds m phi_e phi_e^T to A.  Their
work enters the energy balance.

Time stepping
-------------
Fixed step dt from touchdown (contact onset exact: the integration starts at
tau = 0 with the contact velocity sqrt(2 g h); the tire force there is the law's
right limit, the damper's C sqrt(2 g h) -- starting from F_n(0) = 0 would smear
that jump over the first step and make the whole response first order in dt).  The ROM part uses the
transition-matrix step of :class:`integrators.CacciolaMuscolino` on
q'' + 2 zeta w q' + w^2 q = N(t) where N collects everything else (gamma, the
inertial coupling, gravity, tire): q1, q1' = Theta0 [q0, q0'] + Gamma0 e2 N0 +
Gamma1 e2 N1 (exact linear part, trapezoid-exact for N linear in time).  The
mass uses the trapezoidal (average-acceleration Newmark) rule Z1 = Z0 + dt Z0'
+ dt^2/4 (Z0'' + Z1''), Z1' = Z0' + dt/2 (Z0'' + Z1'').  Both treat the
coupling forces at the two ends of the step, so the coupled scheme is implicit
and second order; the unknowns y = (Z1'', N1) (1 + l of them) solve the
equations of motion at t1 by Newton (Jacobian by forward-mode AD; convergence
||dy|| <= rtol (||y|| + g)).  Derivatives go through the converged solution by
the implicit function theorem (one Newton correction with a frozen Jacobian),
steps are rematerialised in reverse mode (``jax.checkpoint``).  A non-converged
or non-finite step is flagged (``result``, iterations, residual, first failing
step); the run and batched sweeps carry on.  Newton: the Jacobian at the
extrapolated guess, one update, then the update at that point is both the
convergence test (eq. 37's criterion) and the differentiable last step; the cases
that do not pass continue with full Newton iterations.

Batches: a leading case axis on any rig or case leaf runs as ONE integration
with the cases on the arrays' last axis (every step is elementwise over the
cases, which XLA vectorises; vmap over single cases also works but runs the
step several times slower).

Outputs: histories at every ``save_every`` steps, exact and smooth peaks over
all steps (:func:`smooth_max`), energies (trapezoidal work integrals of the
nonconservative and nonlinear forces) and the energy balance.
"""

from __future__ import annotations

import warnings
from typing import Any, Mapping, Optional, Sequence, overload

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax.core import Tracer
from jaxtyping import Array, ArrayLike, Float

import integrators as itg
from integrators._linalg import solve_small
from integrators._results import where_results

from . import _polynomial as poly
from ._data import seed_data
from ._extra_forces import AugmentedROM, ExtraForce
from ._model import ModalROM
from ._tire import Tire

G_STANDARD = 9.80665
MAX_ATTITUDE_DEG = 45.0
WHEEL_DOFS = ("wheel:x", "wheel:y", "wheel:z")
WHEEL_ROTATION_DOFS = ("wheel:rx", "wheel:ry", "wheel:rz")


# ----------------------------------------------------------------------------- smooth max
def smooth_max(x, temperature, axis=-1):
    """Log-sum-exp maximum T log sum exp(x / T) along ``axis``.

    Differentiable everywhere; max(x) <= smooth_max <= max(x) + T log(n) for n
    samples (the bias is about T log(number of samples within a few T of the
    peak)).  ``temperature`` T is in the units of x.
    """
    x = jnp.asarray(x)
    t = jnp.asarray(temperature, x.dtype)
    return t * jax.nn.logsumexp(x / t, axis=axis)


def _lse_update(state, x, temperature):
    """Online log-sum-exp: state (m, s) with smooth_max = m + T log s."""
    m, s = state
    d = (x - m) / temperature
    e = jnp.exp(-jnp.abs(d))  # one exponential: rescale s when x is the new maximum
    return jnp.maximum(m, x), jnp.where(d <= 0, s + e, s * e + 1.0)


def _lse_value(state, temperature):
    m, s = state
    return m + temperature * jnp.log(s)


# ----------------------------------------------------------------------------- cases
def _is_number(x) -> bool:
    return isinstance(x, (int, float, np.integer, np.floating)) or (
        isinstance(x, (np.ndarray, jax.Array)) and not isinstance(x, Tracer)
    )


PAPER_MASS_SHARE = 0.5
"""Share of Table 4's equivalent mass carried by the modelled leg and its wheel in the paper's drops.

Seed 000's gear is a one-piece bow (1400 mm long, 400 mm high) "fixed to the fuselage" at the top and with
"the junction to wheels" at the bottom; in the drop rig "the wheels were fixed to the bottom of the landing
gear, and the equivalent mass of the aircraft was fixed to the junction to fuselage", and "the degrees of
freedom except the vertical direction ... were limited by the drop-test platform" (section 4.2).  So one
equivalent mass sits at the centre of a symmetric bow that lands on two wheels at once.  The ROM (and the
virtual article, ``rom.articles``) is ONE leg clamped at the fuselage junction, and Table 2 loads one wheel
junction: in a level drop (A, B) symmetry gives each leg and wheel half of the mass.  Case C pitches the
whole bow about the lateral axis, which keeps the left-right symmetry, so the half still holds.  The paper
does not say whether Table 4's mass is per leg or for the whole gear; 0.5 reads it as the whole gear (the
mass of a light aircraft's main gear pair), 1.0 as per leg."""


class DropCase(eqx.Module):
    """One drop: equivalent mass (kg), release height above touchdown (m), attitude (deg).

    ``forward_speed`` (m/s, 0 on the rig) enters the tire slip angle;
    ``lift_factor`` L is the optional CS-23.473 wing lift L M g (0 = the paper).
    ``mass_share`` (0 < s <= 1, default 1): the share of ``mass`` carried by the modelled leg and wheel; the
    drop runs with the carried mass s M (:attr:`carried_mass`: it enters the rigid-body equation, the lift
    and the CS-23.725 effective mass) and reports the force on the modelled wheel.  The default 1 is a rig
    with one leg; the paper's cases (:data:`PAPER_DROP_CASES`) carry :data:`PAPER_MASS_SHARE` = 0.5 (a
    symmetric bow landing on two wheels; the reasoning is in that constant's docstring).  Accelerations of
    the mass do not depend on the share's split (every leg sees the same motion); forces scale with it.

    Left out: the attitude (case C) pitches the gear about its lateral axis, so sin(theta) of the ground load
    acts along the out-of-plane axis x.  A ROM without ``wheel:x`` (the Table 2 ROM keeps only the in-plane
    modes that move ``wheel:z``: neither Table 2 nor a vertical drop identifies the out-of-plane modes) feels
    only the cos(theta) component; the out-of-plane bending of the bow under case C is not modelled (see
    :class:`DropRig` and the module docstring).
    Leaves may be arrays with a leading batch axis (see :func:`stack_cases`).
    """

    mass: Float[Array, "*b"]
    height: Float[Array, "*b"]
    attitude_deg: Float[Array, "*b"]
    forward_speed: Float[Array, "*b"]
    lift_factor: Float[Array, "*b"]
    mass_share: Float[Array, "*b"]
    name: str = eqx.field(static=True, default="case")

    def __init__(self, mass: ArrayLike, height: ArrayLike, attitude_deg: ArrayLike = 0.0,
                 forward_speed: ArrayLike = 0.0, lift_factor: ArrayLike = 0.0, name: str = "case",
                 mass_share: ArrayLike = 1.0):
        checks = (
            ("mass", mass, lambda v: np.all(v > 0), "> 0 kg"),
            ("height", height, lambda v: np.all(v >= 0), ">= 0 m (release height above touchdown)"),
            ("attitude_deg", attitude_deg, lambda v: np.all(np.abs(v) <= MAX_ATTITUDE_DEG),
             f"within +-{MAX_ATTITUDE_DEG:g} degrees"),
            ("lift_factor", lift_factor, lambda v: np.all((v >= 0) & (v < 1)),
             "in [0, 1) (CS-23.473 allows at most 2/3)"),
            ("mass_share", mass_share, lambda v: np.all((v > 0) & (v <= 1)),
             "in (0, 1] (share of the mass carried by the modelled leg/wheel)"),
        )
        for arg, value, ok, expected in checks:
            if _is_number(value):
                v = np.asarray(value, float)
                if not np.all(np.isfinite(v)) or not ok(v):
                    raise ValueError(f"DropCase {arg} must be {expected}, got {value!r}")
        if _is_number(forward_speed) and not np.all(np.isfinite(np.asarray(forward_speed, float))):
            raise ValueError(f"DropCase forward_speed must be finite (m/s), got {forward_speed!r}")
        values = (mass, height, attitude_deg, forward_speed, lift_factor, mass_share)
        if all(_is_number(v) for v in values):
            # One batch shape for all leaves, so a batch of cases vmaps as a whole.
            shape = np.broadcast_shapes(*(np.shape(v) for v in values))
            mass, height, attitude_deg, forward_speed, lift_factor, mass_share = (
                jnp.broadcast_to(jnp.asarray(v, jnp.float64), shape) for v in values)
        cast = lambda v: jnp.asarray(v, jnp.float64) if _is_number(v) else v  # noqa: E731
        self.mass = cast(mass)
        self.height = cast(height)
        self.attitude_deg = cast(attitude_deg)
        self.forward_speed = cast(forward_speed)
        self.lift_factor = cast(lift_factor)
        self.mass_share = cast(mass_share)
        self.name = str(name)

    @property
    def carried_mass(self):
        """mass_share x mass (kg): what the modelled leg and wheel carry."""
        return self.mass_share * self.mass

    @property
    def contact_velocity(self):
        """sqrt(2 g h), m/s (free fall from release to touchdown)."""
        return jnp.sqrt(2.0 * G_STANDARD * self.height)

    def to_dict(self) -> dict:
        return {"name": self.name, "mass_kg": float(self.mass), "height_m": float(self.height),
                "attitude_deg": float(self.attitude_deg), "forward_speed_m_s": float(self.forward_speed),
                "lift_factor": float(self.lift_factor), "mass_share": float(self.mass_share)}


def _paper_cases() -> dict[str, DropCase]:
    d = seed_data("landing_gear")["drop_cases"]
    return {n: DropCase(m, h, a, name=n, mass_share=PAPER_MASS_SHARE) for n, m, h, a in
            zip(d["name"], d["equivalent_mass_kg"], d["height_m"], d["aoa_deg"])}


class _PaperCases(Mapping):
    """A read-only mapping that builds its DropCases when asked: an import makes no JAX array (that would
    start JAX's backend before the application chose its float precision and device count)."""

    def __getitem__(self, name: str) -> DropCase:
        return _paper_cases()[name]

    def __iter__(self):
        return iter(seed_data("landing_gear")["drop_cases"]["name"])

    def __len__(self) -> int:
        return len(seed_data("landing_gear")["drop_cases"]["name"])

    def __repr__(self) -> str:
        return f"PAPER_DROP_CASES({list(self)})"


PAPER_DROP_CASES: Mapping[str, DropCase] = _PaperCases()
"""Table 4 of seed 000: A 120 kg / 0.136 m / 0 deg, B 131 kg / 0.46 m / 0 deg, C 136 kg / 0.46 m / 12 deg, each
with ``mass_share`` = :data:`PAPER_MASS_SHARE` (half the equivalent mass on the modelled leg)."""

PAPER_ERRORS_PCT = {"A": 4.33, "B": 5.36, "C": 4.55}
"""Maximum simulation-vs-test error the paper reports per case (its recordings are not published)."""


def stack_cases(cases: Sequence[DropCase]) -> DropCase:
    """Stack cases into one DropCase with a leading batch axis (for vmap)."""
    cases = list(cases)
    if not cases:
        raise ValueError("stack_cases needs at least one DropCase")
    leaves = [jnp.stack([jnp.asarray(getattr(c, f)) for c in cases]) for f in
              ("mass", "height", "attitude_deg", "forward_speed", "lift_factor", "mass_share")]
    return DropCase(*leaves[:5], name="+".join(c.name for c in cases), mass_share=leaves[5])


CASE_COLUMNS = {
    "name": "case name",
    "mass_kg": "equivalent mass, kg",
    "height_m": "release height, m",
    "attitude_deg": "attitude (pitch / AOA), deg",
    "forward_speed_m_s": "forward speed, m/s (optional, default 0)",
    "lift_factor": "CS-23.473 lift factor (optional, default 0)",
    "mass_share": "share of the mass on the modelled leg/wheel (optional, default 1; Table 4 in the paper: 0.5)",
}


def read_cases(path) -> list[DropCase]:
    """Drop cases from a CSV with columns name, mass_kg, height_m, attitude_deg[, forward_speed_m_s, lift_factor,
    mass_share].  A file without ``mass_share`` (the earlier format) reads as 1: the modelled leg carries the
    whole mass, as such files were flown before the column existed."""
    import csv

    with open(path, newline="") as fh:
        rows = [r for r in csv.reader(fh) if r and not r[0].lstrip().startswith("#")]
    if not rows:
        raise ValueError(f"{path}: empty case file; expected a header {list(CASE_COLUMNS)}")
    header = [h.strip() for h in rows[0]]
    unknown = [h for h in header if h not in CASE_COLUMNS]
    if unknown:
        raise ValueError(f"{path}: unknown column(s) {unknown}; allowed columns: "
                         + ", ".join(f"{k} ({v})" for k, v in CASE_COLUMNS.items()))
    missing = [h for h in ("mass_kg", "height_m") if h not in header]
    if missing:
        raise ValueError(f"{path}: missing required column(s) {missing}")
    cases = []
    for i, row in enumerate(rows[1:], 1):
        if len(row) != len(header):
            raise ValueError(f"{path}: row {i} has {len(row)} fields, the header has {len(header)}")
        rec = dict(zip(header, (c.strip() for c in row)))
        try:
            num = {k: float(v) for k, v in rec.items() if k != "name"}
        except ValueError as exc:
            raise ValueError(f"{path}: row {i}: {exc}") from None
        cases.append(DropCase(num["mass_kg"], num["height_m"], num.get("attitude_deg", 0.0),
                              num.get("forward_speed_m_s", 0.0), num.get("lift_factor", 0.0),
                              name=rec.get("name", f"case{i}"), mass_share=num.get("mass_share", 1.0)))
    return cases


# ----------------------------------------------------------------------------- the rig
# Batch layout: inside the time stepping every array carries the modal/structural axes FIRST and
# the cases' batch axes LAST (a single case has none).  Every operation is then elementwise and
# contiguous over the cases, which XLA vectorises far better than the batch-first layout of vmap
# (a vmapped step of this size ran at about a tenth of the speed).
def _dot(a, b):
    """sum_i a[i, ...] b[i, ...] (modal dot product, batch axes last)."""
    return jnp.sum(a * b, axis=0)


def _matvec(m, x):
    """sum_j m[i, j, ...] x[j, ...]."""
    return jnp.sum(m * x[None], axis=1)


def _outer(a, b):
    return a[:, None] * b[None, :]


def _eye(n, dtype, n_batch):
    return jnp.eye(n, dtype=dtype).reshape((n, n) + (1,) * n_batch)


class DropRig(eqx.Module):
    """Everything of the drop assembly except the case: gear ROM at the wheel, participation, tire.

    A pytree of arrays (vmap over samples; ``jax.grad`` w.r.t. any leaf).

    Attributes:
        omega, zeta: the ROM's natural frequencies (rad/s) and damping ratios (l,).
        quadratic, cubic: the ROM's a^r_jk, b^r_jkm (or None = linear).
        wheel_shapes: phi at wheel:x, wheel:y, wheel:z (3, l) (zero rows for DOFs the ROM lacks).
        rotation_shapes: phi at wheel:rx, wheel:ry, wheel:rz (3, l) (zero rows if absent).
        participation: Gamma_x, Gamma_y, Gamma_z = Phi_full^T M_g r (3, l), kg^0.5.
        gear_mass: m_g, kg (moves with the mass as a rigid body besides the modal part).
        tire: the :class:`rom.Tire` (also the wheel's mass and inertia).
        extra_forces: extra force laws of the gear (:class:`rom.ExtraForce`, e.g. a bump stop
            found by :func:`identification.diagnose`), acting at their DOFs on the modal equations
            (``mass_change`` as added mass).
        extra_shapes: phi at those DOFs (e, l); None without extra forces.
    """

    omega: Float[Array, " l"]
    zeta: Float[Array, " l"]
    quadratic: Optional[Float[Array, "l nq"]]
    cubic: Optional[Float[Array, "l nc"]]
    wheel_shapes: Float[Array, "3 l"]
    rotation_shapes: Float[Array, "3 l"]
    participation: Float[Array, "3 l"]
    gear_mass: Float[Array, ""]
    tire: Tire
    extra_forces: tuple = ()
    extra_shapes: Optional[Float[Array, "e l"]] = None

    @classmethod
    def from_model(cls, model: ModalROM, tire: Optional[Tire] = None, *, participation=None,
                   gear_mass=None, extra_forces: Sequence[ExtraForce] = (), warn: bool = True) -> "DropRig":
        """The rig for a gear ROM with (at least) the wheel-junction DOF ``wheel:z``.

        ``participation``: mapping axis -> (l,) Gamma (keys "x", "y", "z") or a
        (3, l) array; default ``model.meta["participation_<axis>"]``.  ``gear_mass``
        (kg) default ``model.meta["gear_mass_kg"]``.  ``model`` may be a
        :class:`rom.AugmentedROM` (its extra forces join ``extra_forces``).
        """
        if isinstance(model, AugmentedROM):
            extra_forces = tuple(model.extra_forces) + tuple(extra_forces)
            model = model.model
        if not isinstance(model, ModalROM):
            raise TypeError(f"model must be a rom.ModalROM or rom.AugmentedROM, got {type(model).__name__}")
        extra_forces = AugmentedROM(model, extra_forces).extra_forces  # its checks (types, DOFs)
        stateful = [f.law for f in extra_forces if f.hysteretic]
        if stateful:
            raise ValueError(f"extra_forces: the drop rig does not integrate the internal state of {stateful} "
                             f"(hysteretic laws); simulate them with identification.simulate_augmented")
        if "wheel:z" not in model.dofs:
            raise ValueError(
                f"the drop model needs the wheel-junction DOF 'wheel:z' (vertical, where the tire acts); "
                f"the model has DOFs {list(model.dofs)}"
            )
        l = model.n_modes
        dtype = model.omega.dtype
        zero = jnp.zeros(l, dtype)
        rows = [model.phi[model.dof_index(d)] if d in model.dofs else zero for d in WHEEL_DOFS]
        rot = [model.phi[model.dof_index(d)] if d in model.dofs else zero for d in WHEEL_ROTATION_DOFS]
        meta = model.meta
        if participation is None:
            if any(f"participation_{a}" in meta for a in "xyz"):
                participation = {a: meta[f"participation_{a}"] for a in "xyz" if f"participation_{a}" in meta}
            else:
                if warn:
                    warnings.warn(
                        "model.meta has no participation factors (participation_z) nor gear_mass_kg: the "
                        "gear's own inertia relative to the base is neglected (massless-gear approximation; "
                        "pass participation=/gear_mass= or use rom.participation_from_article)",
                        UserWarning, stacklevel=2)
                participation = {}
                gear_mass = 0.0 if gear_mass is None else gear_mass
        if isinstance(participation, Mapping):
            bad = [k for k in participation if k not in ("x", "y", "z")]
            if bad:
                raise ValueError(f"participation keys must be 'x', 'y', 'z', got {bad}")
            part = jnp.stack([jnp.asarray(participation.get(a, zero), dtype).reshape(-1) for a in "xyz"])
        else:
            part = jnp.asarray(participation, dtype)
        if part.shape != (3, l):
            raise ValueError(f"participation must have shape (3, {l}) (axes x, y, z by mode), got {part.shape}")
        if gear_mass is None:
            if "gear_mass_kg" in meta:
                gear_mass = meta["gear_mass_kg"]
            else:
                # The retained modes' effective mass is a lower bound of the gear mass.
                gear_mass = float(np.sum(np.asarray(part[2]) ** 2))
        if _is_number(gear_mass) and not float(gear_mass) >= 0:
            raise ValueError(f"gear_mass must be >= 0 kg, got {gear_mass!r}")
        shapes = jnp.stack([model.phi[model.dof_index(f.dof)] for f in extra_forces]) if extra_forces else None
        return cls(model.omega, model.zeta, model.quadratic, model.cubic, jnp.stack(rows), jnp.stack(rot),
                   part, jnp.asarray(gear_mass, dtype), Tire.paper() if tire is None else tire, extra_forces, shapes)

    @property
    def n_modes(self) -> int:
        return self.omega.shape[-1]

    def linear(self) -> "DropRig":
        """The same rig with gamma = 0."""
        return DropRig(self.omega, self.zeta, None, None, self.wheel_shapes, self.rotation_shapes,
                       self.participation, self.gear_mass, self.tire, self.extra_forces, self.extra_shapes)

    # The methods below work on a rig whose leaves are unbatched or carry the cases on TRAILING
    # axes (the stepping layout, see _to_stepping_layout).
    def global_vectors(self, attitude_deg):
        """w_X, w_Y, w_Z (wheel motion per modal coordinate, global axes) and Gamma_Z for a pitch attitude."""
        th = jnp.deg2rad(attitude_deg)
        c, s = jnp.cos(th), jnp.sin(th)
        px, py, pz = self.wheel_shapes
        w_z = c * pz + s * px
        w_x = c * px - s * pz
        gamma_z = c * self.participation[2] + s * self.participation[0]
        return w_x, py, w_z, gamma_z

    def mass_matrix(self):
        """A = I + wheel mass and inertia contributions (+ added masses of extra forces), (l, l, *batch)."""
        ws, rs, t = self.wheel_shapes, self.rotation_shapes, self.tire
        l = ws.shape[1]
        inertia = (t.inertia_xx, t.inertia_xx, t.inertia_zz)
        a = _eye(l, ws.dtype, ws.ndim - 2) + t.mass * sum(_outer(ws[k], ws[k]) for k in range(3))
        for k, f in enumerate(self.extra_forces):
            if f.spec.added_mass_index is not None:
                assert self.extra_shapes is not None  # given with the extra forces
                a = a + f.added_mass * _outer(self.extra_shapes[k], self.extra_shapes[k])
        return a + sum(inertia[k] * _outer(rs[k], rs[k]) for k in range(3))


DROP_SOLVERS = {"cacciola-muscolino": itg.CoupledCacciolaMuscolino, "etdrk4": itg.CoupledETDRK4}
"""The drop's time steppers by name (``DropSettings.solver``): the coupled step of each engine solver."""
DROP_ADJOINTS = {"checkpoint": itg.CheckpointAdjoint, "discrete": itg.DiscreteAdjoint}
"""How ``jax.grad`` goes through a drop (``DropSettings.adjoint``)."""


class DropSettings(eqx.Module):
    """Numerical settings (static: changing them recompiles).

    duration (s) from touchdown; dt (s) step; save_every: history stride in
    steps; rtol, max_iterations: the coupled Newton; temperature: relative
    smooth-max temperature (times M g for forces, g for accelerations, 0.01 m
    for displacements); g: gravity (m/s^2); effective_mass_rule: CS-23.725(b).
    solver: ``"cacciola-muscolino"`` (the papers' transition-matrix step with the
    trapezoidal rule for the mass, implicit, order 2) or ``"etdrk4"`` (explicit,
    order 4: the rig's equations solved at each stage; stable while the tire's
    rate on the mass keeps dt inside RK4's region); adjoint: how ``jax.grad``
    goes through the run, ``"checkpoint"`` (autodiff, each step rematerialised)
    or ``"discrete"`` (the hand-written reverse pass of the steps, reverse mode
    only); progress: a progress bar over the save blocks (one per run, all cases
    of a batched run together).
    """

    duration: float = eqx.field(static=True, default=0.5)
    dt: float = eqx.field(static=True, default=5e-5)
    save_every: int = eqx.field(static=True, default=10)
    rtol: float = eqx.field(static=True, default=1e-11)
    max_iterations: int = eqx.field(static=True, default=20)
    temperature: float = eqx.field(static=True, default=1e-3)
    g: float = eqx.field(static=True, default=G_STANDARD)
    effective_mass_rule: bool = eqx.field(static=True, default=False)
    solver: str = eqx.field(static=True, default="cacciola-muscolino")
    adjoint: str = eqx.field(static=True, default="checkpoint")
    progress: bool = eqx.field(static=True, default=False)

    def __check_init__(self):
        if not (self.dt > 0 and self.duration > 0 and self.duration >= self.dt):
            raise ValueError(f"DropSettings needs duration >= dt > 0, got duration={self.duration}, dt={self.dt}")
        if self.solver not in DROP_SOLVERS:
            raise ValueError(f"DropSettings solver must be one of {sorted(DROP_SOLVERS)}, got {self.solver!r}")
        if self.adjoint not in DROP_ADJOINTS:
            raise ValueError(f"DropSettings adjoint must be one of {sorted(DROP_ADJOINTS)}, got {self.adjoint!r}")
        if not (isinstance(self.save_every, int) and self.save_every >= 1):
            raise ValueError(f"save_every must be a positive int, got {self.save_every!r}")

    @property
    def n_saves(self) -> int:
        return max(1, int(round(self.duration / self.dt)) // self.save_every)

    @property
    def n_steps(self) -> int:
        return self.n_saves * self.save_every


@overload
def scale_stiffness(model: ModalROM, factor) -> ModalROM: ...
@overload
def scale_stiffness(model: DropRig, factor) -> DropRig: ...
def scale_stiffness(model, factor):
    """The structure with its whole stiffness scaled by ``factor`` (a ``ModalROM`` or a ``DropRig``).

    A common factor k on the full-order stiffness (the laminate's moduli, say) leaves the mass-normalised
    mode shapes unchanged and scales every stiffness term of the modal equations alike:
    omega^2 -> k omega^2 (omega -> sqrt(k) omega), quadratic a -> k a, cubic b -> k b.  The balance of linear
    and nonlinear stiffness is kept, so the static response obeys the closed form q_k(F) = q_1(F / k)
    (the nominal displacement at 1/k of the load).  Scaling omega alone with a and b fixed, as a
    perturbation of ``rig.omega`` does, changes that balance instead.  ``factor`` may be an array with
    leading batch axes matching the model's (a sweep's cases); it must be positive."""
    if _is_number(factor) and not np.all(np.asarray(factor, float) > 0):
        raise ValueError(f"stiffness factor must be > 0, got {factor!r}")
    omega = jnp.asarray(model.omega)
    k = jnp.asarray(factor, omega.dtype)
    if k.ndim > omega.ndim - 1:
        raise ValueError(f"stiffness factor of shape {k.shape} has more axes than the model's batch axes "
                         f"(omega has shape {omega.shape})")

    def times_k(x):  # k's axes are the leading (batch) axes of x
        return jnp.reshape(k, k.shape + (1,) * (jnp.ndim(x) - k.ndim)) * x

    omega_k = jnp.sqrt(jnp.reshape(k, k.shape + (1,) * (omega.ndim - k.ndim))) * omega
    quad = None if model.quadratic is None else times_k(model.quadratic)
    cubic = None if model.cubic is None else times_k(model.cubic)
    if isinstance(model, ModalROM):
        return ModalROM(omega_k, model.zeta, model.phi, model.dofs, quad, cubic, model.meta, model.omega.dtype)
    if not isinstance(model, DropRig):
        raise TypeError(f"scale_stiffness takes a rom.ModalROM or rom.DropRig, got {type(model).__name__}")
    out = eqx.tree_at(lambda r: r.omega, model, omega_k)
    if quad is not None:
        out = eqx.tree_at(lambda r: r.quadratic, out, quad)
    if cubic is not None:
        out = eqx.tree_at(lambda r: r.cubic, out, cubic)
    return out


# ----------------------------------------------------------------------------- results
class DropResult(eqx.Module):
    """Histories (at the save times) and scalars of drop(s); leading batch axes if batched.

    Sign conventions: global Z up; mass displacement 0 at touchdown (negative
    while compressing); ``gear_deflection`` = w_Z . q, the upward motion of the
    wheel relative to the mass (positive when the gear compresses);
    ``stroke`` = -min Z; accelerations are kinematic (free fall = -1 g);
    ``peak_load_factor`` = max (Z'' + g) / g (what an accelerometer on the mass
    reads; 1 at rest on the ground).
    """

    # JAX arrays from the ROM drop, NumPy arrays (and a float contact velocity) from the full-order
    # reference (rom._drop_full)
    t: Float[Array | np.ndarray, "*b T"]
    mass_displacement: Float[Array | np.ndarray, "*b T"]
    mass_velocity: Float[Array | np.ndarray, "*b T"]
    mass_acceleration: Float[Array | np.ndarray, "*b T"]
    tire_normal_force: Float[Array | np.ndarray, "*b T"]
    tire_lateral_force: Float[Array | np.ndarray, "*b T"]
    gear_deflection: Float[Array | np.ndarray, "*b T"]
    wheel_vertical_position: Float[Array | np.ndarray, "*b T"]
    wheel_lateral_position: Float[Array | np.ndarray, "*b T"]
    q: Float[Array | np.ndarray, "*b T l"]
    energy: dict
    peaks: dict
    contact_velocity: Float[Array | np.ndarray, "*b"] | float
    result: itg.RESULTS
    newton_iterations: Any
    residual: Any
    first_failure: Any
    g: float = eqx.field(static=True, default=G_STANDARD)

    @property
    def peak_acceleration_g(self):
        """Peak kinematic acceleration of the mass, g (free fall = -1 g)."""
        return self.peaks["acceleration"] / self.g

    @property
    def peak_accelerometer_g(self):
        """Peak reading of an accelerometer on the mass, g: kinematic + 1 g (= ``peaks["load_factor"]``)."""
        return self.peaks["load_factor"]

    @property
    def accelerometer_g(self):
        """History of what an accelerometer on the mass reads, g: (Z'' + g) / g (0 in free fall, 1 at rest)."""
        return (self.mass_acceleration + self.g) / self.g

    @property
    def peak_tire_force(self):
        return self.peaks["tire_force"]

    @property
    def max_deflection(self):
        return self.peaks["deflection"]

    @property
    def succeeded(self):
        return self.result == itg.RESULTS.successful


_RIG_CORE_NDIM = {"omega": 1, "zeta": 1, "quadratic": 2, "cubic": 2, "wheel_shapes": 2, "rotation_shapes": 2,
                  "participation": 2, "gear_mass": 0}


# ----------------------------------------------------------------------------- batch layout
def _leaf_core_ndims(rig: DropRig, case: DropCase):
    """(rig, case) trees of each leaf's unbatched rank (tire and case leaves are scalars)."""
    cores = {k: (None if getattr(rig, k) is None else v) for k, v in _RIG_CORE_NDIM.items()}
    # a tree of ranks shaped like a DropRig (a prefix tree for the batch layout), not arrays
    rig_cores = DropRig(**cores, tire=jax.tree.map(lambda _: 0, rig.tire),  # pyright: ignore[reportArgumentType]
                        extra_forces=jax.tree.map(lambda _: 1, rig.extra_forces),  # parameter vectors
                        extra_shapes=None if rig.extra_shapes is None else 2)  # pyright: ignore[reportArgumentType]
    return rig_cores, jax.tree.map(lambda _: 0, case)


def _batch_size(rig: DropRig, case: DropCase) -> Optional[int]:
    """The cases' leading batch size (None when unbatched); every batched leaf must agree."""
    sizes = set()
    for tree, cores in zip((rig, case), _leaf_core_ndims(rig, case)):
        for x, core in zip(jax.tree.leaves(tree), jax.tree.leaves(cores)):
            extra = jnp.ndim(x) - core
            if extra > 1:
                raise ValueError(f"drop rig/case leaves may carry one leading batch axis, got shape {jnp.shape(x)}")
            if extra == 1:
                sizes.add(jnp.shape(x)[0])
    if len(sizes) > 1:
        raise ValueError(f"the batched rig and case leaves disagree on the number of cases: {sorted(sizes)}")
    return sizes.pop() if sizes else None


def _to_stepping_layout(rig: DropRig, case: DropCase):
    """Leading case axis -> trailing (unbatched leaves get a trailing axis of length 1 that broadcasts)."""
    def move(x, core):
        x = jnp.asarray(x)
        return jnp.moveaxis(x, 0, -1) if x.ndim > core else x[..., None]

    rig_cores, case_cores = _leaf_core_ndims(rig, case)
    return jax.tree.map(move, rig, rig_cores), jax.tree.map(move, case, case_cores)


# ----------------------------------------------------------------------------- the coupled step
class DropTerm(itg.AbstractCoupledTerm):
    """The drop rig as a term of :func:`integrators.integrate_coupled`: the equivalent mass's vertical
    position Z (the one rigid coordinate) and the gear ROM's modes, with the equations of motion of the
    module docstring written at the end of a step (rigid row first).

    Leaves unbatched (one case) or with the cases on trailing axes; every array of the step then has
    the shape (structure..., *batch).  Built by :func:`drop_term`.
    """

    omega: Float[Array, " l *batch"]
    zeta: Float[Array, " l *batch"]
    tire: Tire
    quadratic: Optional[Float[Array, "l nq *batch"]]
    cubic: Optional[Float[Array, "l nc *batch"]]
    w_x: Float[Array, " l *batch"]
    w_y: Float[Array, " l *batch"]
    w_z: Float[Array, " l *batch"]
    a_mat: Float[Array, "l l *batch"]
    coupling: Float[Array, " l *batch"]
    m_total: Float[Array, " *batch"]
    lift: Float[Array, " *batch"]
    forward_speed: Float[Array, " *batch"]
    g: Float[Array, ""]
    extra_forces: tuple
    extra_shapes: tuple

    @property
    def n_rigid(self) -> int:
        return 1

    def update_scale(self, args):
        return self.g  # the accelerations' natural size

    def contact(self, z, zd, q, v):
        """Tire penetration, normal and lateral force."""
        tau = -(z + _dot(self.w_z, q))
        tau_dot = -(zd + _dot(self.w_z, v))
        fn = self.tire.normal_force(tau, tau_dot)
        fl = self.tire.lateral_force(_dot(self.w_y, v), self.forward_speed + _dot(self.w_x, v), fn)
        return tau, fn, fl

    def restoring_force(self, q):
        """The ROM's polynomial restoring force gamma(q) (its work is the nonlinear part of the strain energy)."""
        return poly.gamma_first(self.quadratic, self.cubic, q)

    def kinetic_energy(self, zd, v):
        """Kinetic energy of the mass, gear and wheel at mass velocity ``zd`` and modal velocities ``v``."""
        return 0.5 * (self.m_total * zd**2 + 2.0 * zd * _dot(self.coupling, v) + _dot(v, _matvec(self.a_mat, v)))

    def extra(self, q, v, dt, partials=False):
        """Modal force of the extra force laws, each law's force and displacement (and partials)."""
        modal, forces, disp, slopes = jnp.zeros_like(q), [], [], []
        for f, ph in zip(self.extra_forces, self.extra_shapes):
            y_e, v_e, dm = _dot(ph, q), _dot(ph, v), _dot(ph, ph) * dt
            if partials:  # the laws are elementwise: tangents of ones give the partial derivatives
                f_e, f_y = jax.jvp(lambda a: f.force(a, v_e, dm), (y_e,), (jnp.ones_like(y_e),))
                f_v = jax.jvp(lambda b: f.force(y_e, b, dm), (v_e,), (jnp.ones_like(v_e),))[1]
                slopes.append((f_y, f_v))
            else:
                f_e = f.force(y_e, v_e, dm)
            modal = modal + ph * f_e
            forces.append(f_e)
            disp.append(y_e)
        return modal, forces, disp, slopes

    def _assemble(self, end, qdd1, fn, fl, gam, f_extra):
        m_total, coupling = self.m_total, self.coupling
        az1 = end.zdd[0]
        r_z = (m_total * (az1 + self.g) - self.lift + _dot(coupling, qdd1) - fn) / m_total
        rhs = (-gam - coupling * (az1 + self.g) - _matvec(self.a_mat - _eye_like(self.a_mat), qdd1)
               + self.w_z * fn + self.w_y * fl + f_extra)
        return jnp.concatenate([r_z[None], end.n - rhs])

    def residual(self, t, end, coeffs, args):
        qdd1 = coeffs.modal_acceleration(end)
        _, fn, fl = self.contact(end.z[0], end.zd[0], end.q, end.v)
        gam = self.restoring_force(end.q)
        return self._assemble(end, qdd1, fn, fl, gam, self.extra(end.q, end.v, coeffs.dt)[0])

    def residual_and_jacobian(self, t, y, start, coeffs, args):
        """R(y) and dR/dy in closed form (the structure of the step and the contact; checked against jacfwd)."""
        end = coeffs.predict(start, y)
        z1, zd1, q1, v1 = end.z[0], end.zd[0], end.q, end.v
        qdd1 = coeffs.modal_acceleration(end)
        tire = self.tire
        tau, tau_dot = -(z1 + _dot(self.w_z, q1)), -(zd1 + _dot(self.w_z, v1))
        one = jnp.ones_like(tau)
        fn = tire.normal_force(tau, tau_dot)
        k_f, c_f = tire.normal_force_partials(tau, tau_dot)
        # The lateral law is elementwise: forward-mode tangents of ones are its partial derivatives.
        v_lat, v_long = _dot(self.w_y, v1), self.forward_speed + _dot(self.w_x, v1)
        lateral = tire.lateral_force
        fl, l_v = jax.jvp(lambda a: lateral(a, v_long, fn), (v_lat,), (one,))
        l_x = jax.jvp(lambda b: lateral(v_lat, b, fn), (v_long,), (one,))[1]
        l_n = jax.jvp(lambda c: lateral(v_lat, v_long, c), (fn,), (one,))[1]
        gam, gam_jac = poly.gamma_and_jacobian_terms(self.quadratic, self.cubic, q1)
        f_extra, _, _, slopes = self.extra(q1, v1, coeffs.dt, partials=True)
        res = self._assemble(end, qdd1, fn, fl, gam, f_extra)
        g1q, g1v, d_qdd = coeffs.dq_dn, coeffs.dv_dn, coeffs.dqdd_dn
        dfn_da = -(k_f * coeffs.dz_dzdd + c_f * coeffs.dzd_dzdd)
        dfn_dn = -(k_f * g1q + c_f * g1v) * self.w_z
        dfl_dn = (l_v * self.w_y + l_x * self.w_x) * g1v + l_n * dfn_dn
        dfl_da = l_n * dfn_da
        m_total, coupling = self.m_total, self.coupling
        eye = _eye_like(self.a_mat)
        top = jnp.concatenate([(1.0 - dfn_da / m_total)[None], coupling * d_qdd / m_total - dfn_dn / m_total])
        left = coupling - self.w_z * dfn_da - self.w_y * dfl_da
        block = (eye + (self.a_mat - eye) * d_qdd[None] + gam_jac * g1q[None] - _outer(self.w_z, dfn_dn)
                 - _outer(self.w_y, dfl_dn))
        for ph, (f_y, f_v) in zip(self.extra_shapes, slopes):
            block = block - _outer(ph, (f_y * g1q + f_v * g1v) * ph)
        jac = jnp.concatenate([top[None], jnp.concatenate([left[:, None], block], axis=1)])
        return res, jac


def _eye_like(a_mat):
    return _eye(a_mat.shape[0], a_mat.dtype, a_mat.ndim - 2)


def _case_batch(rig: DropRig, case: DropCase):
    rig_cores, case_cores = _leaf_core_ndims(rig, case)
    return tuple(jnp.broadcast_shapes(*(jnp.shape(x)[c:] for tree, cores in ((rig, rig_cores), (case, case_cores))
                                        for x, c in zip(jax.tree.leaves(tree), jax.tree.leaves(cores)))))


def drop_term(rig: DropRig, case: DropCase, settings: Optional[DropSettings] = None, lift_force: bool = True, *,
              cases_last: bool = False) -> DropTerm:
    """The drop of ``case`` on ``rig`` as a term of :func:`integrators.integrate_coupled`.

    For scenarios built on the rig (a strut above it, a store beside it): their own term holds this one
    and adds rows and forces.  Rig and case leaves may carry a leading case axis (as for :func:`drop_test`);
    the term's arrays then carry it last, as the engine steps them (``cases_last=True``: the leaves are
    already in that layout).
    """
    settings = DropSettings() if settings is None else settings
    if not cases_last and _batch_size(rig, case) is not None:
        rig, case = _to_stepping_layout(rig, case)
    dtype = rig.omega.dtype
    g = jnp.asarray(settings.g, dtype)
    l = rig.omega.shape[0]
    batch = _case_batch(rig, case)
    w_x, w_y, w_z, gamma_z = (jnp.broadcast_to(x, (l,) + batch) for x in rig.global_vectors(case.attitude_deg))
    lift = case.lift_factor * case.carried_mass * g if lift_force else jnp.zeros((), dtype)
    extra_shapes = ()
    if rig.extra_forces:
        shapes = rig.extra_shapes
        assert shapes is not None  # given with the extra forces
        extra_shapes = tuple(jnp.broadcast_to(shapes[k], (l,) + batch) for k in range(len(rig.extra_forces)))
    return DropTerm(
        omega=rig.omega, zeta=rig.zeta, tire=rig.tire, quadratic=rig.quadratic, cubic=rig.cubic,
        w_x=w_x, w_y=w_y, w_z=w_z, a_mat=rig.mass_matrix(), coupling=gamma_z + rig.tire.mass * w_z,
        m_total=jnp.broadcast_to(case.carried_mass + rig.gear_mass + rig.tire.mass, batch),
        lift=jnp.broadcast_to(lift, batch), forward_speed=jnp.broadcast_to(case.forward_speed, batch),
        g=g, extra_forces=tuple(rig.extra_forces), extra_shapes=extra_shapes)


def _touchdown(term: DropTerm, rig: DropRig, case: DropCase, settings: DropSettings, batch):
    """The state at touchdown (Z = 0, q = q' = 0, Z' = -sqrt(2 g h)), its accelerations from the mass matrix."""
    dtype = rig.omega.dtype
    l = rig.omega.shape[0]
    v0 = jnp.sqrt(2.0 * term.g * case.height)
    zeros = jnp.zeros(batch, dtype)
    q_init = jnp.zeros((l,) + batch, dtype)
    # Touchdown: tau = 0 with the tire entering, so the force is the right limit (the damper acts at once).
    fn0 = jnp.broadcast_to(rig.tire.touchdown_force(v0), batch)
    fl0 = rig.tire.lateral_force(_dot(term.w_y, q_init), case.forward_speed + _dot(term.w_x, q_init), fn0)
    m_total, coupling = term.m_total, term.coupling
    big_m = jnp.concatenate([jnp.concatenate([jnp.broadcast_to(m_total, batch)[None], coupling])[None],
                             jnp.concatenate([coupling[:, None], jnp.broadcast_to(term.a_mat, (l, l) + batch)],
                                             axis=1)])
    f_extra0, fs0, _, _ = term.extra(q_init, q_init, jnp.asarray(settings.dt, dtype))
    rhs0 = jnp.concatenate([(-m_total * term.g + term.lift + fn0)[None],
                            -coupling * term.g + term.w_z * fn0 + term.w_y * fl0 + f_extra0])
    acc0 = solve_small(big_m, jnp.broadcast_to(rhs0, (l + 1,) + batch))
    # N = q'' at q = q' = 0 (gamma(0) = 0)
    state0 = itg.CoupledState(zeros[None], jnp.broadcast_to(-v0, batch)[None], acc0[:1], q_init, q_init, acc0[1:])
    return state0, (zeros, fn0, fl0, jnp.zeros_like(q_init), fs0), v0


def _scan_steps(rig: DropRig, case: DropCase, settings: DropSettings, record: bool, lift_force: bool = True):
    """The coupled integration (one case, or cases on trailing axes); observed, saved histories, constants."""
    term = drop_term(rig, case, settings, lift_force, cases_last=True)
    batch = term.m_total.shape  # drop_term broadcasts the rigid leaves to the cases' batch
    dtype = rig.omega.dtype
    state0, forces0, v0 = _touchdown(term, rig, case, settings, batch)
    dt = jnp.asarray(settings.dt, dtype)
    g = term.g
    w_y, w_z = term.w_y, term.w_z
    m_total, coupling = term.m_total, term.coupling
    c_modal, omega2 = 2.0 * rig.zeta * rig.omega, rig.omega**2
    temp = settings.temperature
    temps = {"tire_force": temp * case.carried_mass * g, "acceleration": temp * g, "deflection": temp * 0.01}

    def observe(observed, start, end):
        forces, energy, peaks, lse = observed
        tau0, fn0, fl0, gam0, fe0 = forces
        q0, vq0, q1, v1, z1, az1 = start.q, start.v, end.q, end.v, end.z[0], end.zdd[0]
        tau1, fn1, fl1 = term.contact(z1, end.zd[0], q1, v1)
        gam1 = term.restoring_force(q1)
        _, fe1, ye1, _ = term.extra(q1, v1, dt)
        e_tire, e_lat, e_damp, e_gamma, e_extra = energy
        for ph, f0_, f1_, y1_ in zip(term.extra_shapes, fe0, fe1, ye1):  # work taken by the extra forces
            e_extra = e_extra - 0.5 * (f0_ + f1_) * (y1_ - _dot(ph, q0))
        e_tire = e_tire + 0.5 * (fn0 + fn1) * (tau1 - tau0)
        e_lat = e_lat - 0.5 * (fl0 + fl1) * _dot(w_y, q1 - q0)
        e_damp = e_damp + 0.5 * dt * (_dot(vq0, c_modal * vq0) + _dot(v1, c_modal * v1))
        e_gamma = e_gamma + 0.5 * _dot(gam0 + gam1, q1 - q0)
        defl = _dot(w_z, q1)
        peaks = {"tire_force": jnp.maximum(peaks["tire_force"], fn1),
                 "acceleration": jnp.maximum(peaks["acceleration"], az1),
                 "deflection": jnp.maximum(peaks["deflection"], defl),
                 "stroke": jnp.maximum(peaks["stroke"], -z1)}
        lse = {"tire_force": _lse_update(lse["tire_force"], fn1, temps["tire_force"]),
               "acceleration": _lse_update(lse["acceleration"], az1, temps["acceleration"]),
               "deflection": _lse_update(lse["deflection"], defl, temps["deflection"])}
        return (tau1, fn1, fl1, gam1, fe1), (e_tire, e_lat, e_damp, e_gamma, e_extra), peaks, lse

    def energies(state, energy):
        z, zd, q, v = state.z[0], state.zd[0], state.q, state.v
        kinetic = term.kinetic_energy(zd, v)
        potential = g * (m_total * z + _dot(coupling, q)) - term.lift * z
        strain = 0.5 * _dot(omega2, q**2) + energy[3]
        return kinetic, potential, strain

    def keep(end, observed):
        forces, energy = observed[:2]
        z, q = end.z[0], end.q
        kin, pot, strain = energies(end, energy)
        return (z, end.zd[0], end.zdd[0], forces[1], forces[2], _dot(w_z, q), z + _dot(w_z, q), _dot(w_y, q), q,
                kin, pot, strain, energy[0], energy[1], energy[2], energy[4])

    zero = jnp.zeros(batch, dtype)
    neg = jnp.full(batch, -1e30, dtype)
    observed0 = (forces0, (zero, zero, zero, zero, zero),
                 {"tire_force": forces0[1], "acceleration": state0.zdd[0], "deflection": zero, "stroke": zero},
                 {k: (neg, zero) for k in ("tire_force", "acceleration", "deflection")})
    solver = DROP_SOLVERS[settings.solver](rtol=settings.rtol, max_iterations=settings.max_iterations,
                                           checkpoint_names=("drop_newton_jacobian", "drop_newton_solution"))
    end, observed, hist, flags = itg.integrate_coupled(
        term, solver, state0=state0, dt=dt, n_saves=settings.n_saves, save_every=settings.save_every,
        observe=observe, observed0=observed0, record=keep if record else None,
        adjoint=DROP_ADJOINTS[settings.adjoint](), progress=settings.progress)
    kin0, pot0, strain0 = energies(state0, observed0[1])
    info: dict[str, Any] = dict(m_total=m_total, v0=v0, e0=kin0 + pot0 + strain0, temps=temps, tire_k=rig.tire.vertical_stiffness,
                initial=(state0, forces0), energies=energies, batch=batch)
    return (end, observed, flags), hist, info


def _summarise(carry, hist, info, case: DropCase, settings: DropSettings, record: bool):
    state, (forces, energy, peaks, lse), flags = carry
    temps = info["temps"]
    stroke = peaks["stroke"]
    g = settings.g
    kin, pot, strain = info["energies"](state, energy)
    e_tire, e_lat, e_damp, e_gamma, e_extra = energy
    tau_end, fn_end = forces[0], forces[1]
    stored_tire = 0.5 * info["tire_k"] * jnp.where(fn_end > 0, jnp.maximum(tau_end, 0.0), 0.0) ** 2
    total_end = kin + pot + strain + e_tire + e_lat + e_damp + e_extra
    scale = info["m_total"] * g * (case.height + stroke)
    peak = {
        "tire_force": peaks["tire_force"],
        "acceleration": peaks["acceleration"],
        "deflection": peaks["deflection"],
        "stroke": stroke,
        "tire_force_smooth": _lse_value(lse["tire_force"], temps["tire_force"]),
        "acceleration_smooth": _lse_value(lse["acceleration"], temps["acceleration"]),
        "deflection_smooth": _lse_value(lse["deflection"], temps["deflection"]),
        "load_factor": (peaks["acceleration"] + g) / g,
        "energy_absorbed_tire": e_tire,
        "energy_dissipated": e_tire - stored_tire + e_lat + e_damp,
        "energy_dissipated_damping": e_damp,
        "energy_dissipated_lateral": e_lat,
        "energy_extra_forces": e_extra,
        "energy_initial": info["e0"],
        "energy_balance_error_end": (total_end - info["e0"]) / scale,
    }
    energy_hist = {}
    if record:
        (z, zd, az, fn, fl, defl, wz, wy, q, k_h, p_h, s_h, et_h, el_h, ed_h, ex_h) = hist
        total = k_h + p_h + s_h + et_h + el_h + ed_h + ex_h
        err = jnp.max(jnp.abs(total - info["e0"]), axis=0) / scale
        peak["energy_balance_error"] = err
        steps = jnp.arange(z.shape[0]).reshape((-1,) + (1,) * (z.ndim - 1))
        after = steps > jnp.argmin(z, axis=0)
        peak["rebound_height"] = jnp.max(jnp.where(after, z, -jnp.inf), axis=0) - jnp.min(z, axis=0)
        peak["rebound_velocity"] = jnp.max(zd, axis=0)
        energy_hist = {"kinetic": k_h, "potential": p_h, "strain": s_h, "tire_absorbed": et_h,
                       "lateral_absorbed": el_h, "damping_dissipated": ed_h, "extra_absorbed": ex_h, "total": total}
    else:
        peak["energy_balance_error"] = jnp.abs(peak["energy_balance_error_end"])
    it_max, res_max, ok, first = flags.max_iterations, flags.max_residual, flags.ok, flags.first_failure
    result = where_results(ok, itg.RESULTS.successful, itg.RESULTS.newton_not_converged)
    return peak, energy_hist, result, it_max, res_max, first


def _drop_one(rig: DropRig, case: DropCase, settings: DropSettings, record: bool = True,
              lift_force: bool = True) -> DropResult:
    """One case, or cases on trailing axes (every leaf of the result then ends with the batch axes)."""
    carry, hist, info = _scan_steps(rig, case, settings, record, lift_force)
    peak, energy_hist, result, it_max, res_max, first = _summarise(carry, hist, info, case, settings, record)
    dtype = rig.omega.dtype
    batch = info["batch"]
    full = lambda x: jnp.broadcast_to(jnp.asarray(x, dtype), batch)  # noqa: E731
    l = rig.omega.shape[0]
    if record:
        t = jnp.arange(0, settings.n_saves + 1, dtype=dtype) * settings.dt * settings.save_every
        assert hist is not None  # recorded
        (state0, forces0) = info["initial"]
        z0, zd0, az0, q0 = state0.z[0], state0.zd[0], state0.zdd[0], state0.q
        wx, wy, wz, _ = rig.global_vectors(case.attitude_deg)
        (z, zd, az, fn, fl, defl, wpos, ypos, q, *_rest) = hist
        cat = lambda a, b: jnp.concatenate([full(a)[None], b])  # noqa: E731
        kin0, pot0, str0 = info["energies"](state0, (0.0, 0.0, 0.0, 0.0, 0.0))
        energy0 = {"kinetic": kin0, "potential": pot0, "strain": str0, "tire_absorbed": 0.0,
                   "lateral_absorbed": 0.0, "damping_dissipated": 0.0, "extra_absorbed": 0.0, "total": info["e0"]}
        energy_hist = {k: cat(energy0[k], v) for k, v in energy_hist.items()}
        hist_out = dict(t=jnp.broadcast_to(t.reshape(t.shape + (1,) * len(batch)), t.shape + batch),
                        mass_displacement=cat(z0, z), mass_velocity=cat(zd0, zd),
                        mass_acceleration=cat(az0, az), tire_normal_force=cat(forces0[1], fn),
                        tire_lateral_force=cat(forces0[2], fl), gear_deflection=cat(_dot(wz, q0), defl),
                        wheel_vertical_position=cat(z0 + _dot(wz, q0), wpos),
                        wheel_lateral_position=cat(_dot(wy, q0), ypos), q=jnp.concatenate([q0[None], q]))
    else:
        empty = jnp.zeros((0,) + batch, dtype)
        hist_out = dict(t=empty, mass_displacement=empty, mass_velocity=empty, mass_acceleration=empty,
                        tire_normal_force=empty, tire_lateral_force=empty, gear_deflection=empty,
                        wheel_vertical_position=empty, wheel_lateral_position=empty,
                        q=jnp.zeros((0, l) + batch, dtype))
    peak = {k: full(v) for k, v in peak.items()}
    return DropResult(**hist_out, energy=energy_hist, peaks=peak, contact_velocity=full(info["v0"]),
                      result=result, newton_iterations=it_max, residual=res_max, first_failure=first, g=settings.g)


def _effective_mass_case(rig, case, settings):
    """CS-23.725(b): W_e = W (h + (1 - L) d) / (h + d), d from a first run with the full mass."""
    first = _drop_one(rig, case, settings, record=False, lift_force=False)
    d = first.peaks["stroke"]
    w_e = case.mass * (case.height + (1.0 - case.lift_factor) * d) / (case.height + d)
    return eqx.tree_at(lambda c: c.mass, case, w_e)


def _run(rig, case, settings, record):
    if settings.effective_mass_rule:
        eff = _effective_mass_case(rig, case, settings)
        res = _drop_one(rig, eff, settings, record, lift_force=False)
        n_j = res.peaks["tire_force"] / (eff.carried_mass * settings.g)
        peaks = dict(res.peaks, effective_mass=eff.mass,
                     limit_load_factor=n_j * eff.mass / case.mass + case.lift_factor)
        return eqx.tree_at(lambda r: r.peaks, res, peaks)
    return _drop_one(rig, case, settings, record)


_run_jit = eqx.filter_jit(_run)


def _batched(rig, case, settings, record):
    """One run for all cases: leading case axes (on any rig or case leaf) moved to trailing for the
    stepping and back to leading on the result (same results as vmap over the cases)."""
    if _batch_size(rig, case) is None:
        return _run(rig, case, settings, record)
    rig_t, case_t = _to_stepping_layout(rig, case)
    res = _run(rig_t, case_t, settings, record)
    return jax.tree.map(lambda x: jnp.moveaxis(x, -1, 0), res)


_batched_jit = eqx.filter_jit(_batched)


# the result's type follows the cases: one DropResult (batched over a sequence of DropCases) or, for named
# cases (a mapping, Table 4 names, None for all of Table 4), a dict name -> DropResult
@overload
def drop_test(model, cases: DropCase | Sequence[DropCase], tire: Optional[Tire] = None, *, settings: Optional[DropSettings] = None,
              record: bool = True, participation=None, gear_mass=None, extra_forces: Sequence[ExtraForce] = (),
              check: bool = True, throw: bool = False, **setting_overrides) -> DropResult: ...
@overload
def drop_test(model, cases: Mapping[str, DropCase] | str | Sequence[str] | None = None, tire: Optional[Tire] = None,
              *, settings: Optional[DropSettings] = None,
              record: bool = True, participation=None, gear_mass=None, extra_forces: Sequence[ExtraForce] = (),
              check: bool = True, throw: bool = False, **setting_overrides) -> dict[str, DropResult]: ...
@overload
def drop_test(model, cases: Sequence[str | DropCase], tire: Optional[Tire] = None, *, settings: Optional[DropSettings] = None,
              record: bool = True, participation=None, gear_mass=None, extra_forces: Sequence[ExtraForce] = (),
              check: bool = True, throw: bool = False, **setting_overrides) -> DropResult | dict[str, DropResult]: ...
def drop_test(model, cases=None, tire: Optional[Tire] = None, *, settings: Optional[DropSettings] = None,
              record: bool = True, participation=None, gear_mass=None, extra_forces: Sequence[ExtraForce] = (),
              check: bool = True, throw: bool = False, **setting_overrides):
    """Drop the gear ROM: one case, a sequence/dict of cases (batched in one jit/vmap call), or all of Table 4.

    ``model``: a :class:`rom.ModalROM` or :class:`rom.AugmentedROM` with ``wheel:z`` (see
    :meth:`DropRig.from_model`; ``extra_forces`` adds force laws such as a bump stop) or a
    :class:`DropRig`; a rig whose leaves carry a leading axis (samples) is vmapped together with the
    cases (same batch size) or alone.  ``cases``: a DropCase, a name "A"/"B"/"C", a list of
    those, a dict name -> DropCase, or None (all three paper cases).  Returns a DropResult (batched
    leaves when several cases) or a dict name -> DropResult for named inputs.  ``check`` warns when the
    gear deflection leaves ``model.meta["validity"]``; ``throw`` raises on a failed contact solve.
    """
    if settings is not None and setting_overrides:
        raise TypeError(f"pass either settings= or setting keywords {sorted(setting_overrides)}, not both")
    settings = DropSettings(**setting_overrides) if settings is None else settings
    if not isinstance(settings, DropSettings):
        raise TypeError(f"settings must be a rom.DropSettings, got {type(settings).__name__}")
    rig = model if isinstance(model, DropRig) else DropRig.from_model(
        model, tire, participation=participation, gear_mass=gear_mass, extra_forces=extra_forces)
    if isinstance(model, DropRig) and tire is not None:
        rig = eqx.tree_at(lambda r: r.tire, rig, tire)
    named = None
    if cases is None:
        cases = dict(PAPER_DROP_CASES)
    if isinstance(cases, str):
        cases = [cases]
    if isinstance(cases, Mapping):
        named = list(cases)
        case_list = list(cases.values())
    elif isinstance(cases, DropCase):
        case_list = None
    else:
        case_list = [_resolve_case(c) for c in cases]
        if all(isinstance(c, str) for c in cases):
            named = list(cases)
    if case_list is None:
        res = _batched_jit(rig, cases, settings, record)
    else:
        res = _batched_jit(rig, stack_cases(case_list), settings, record)
    _report_failures(res, throw)
    base_model = model.model if isinstance(model, AugmentedROM) else model
    if check and isinstance(base_model, ModalROM) and record:
        check_drop_validity(base_model, res)
    if named is not None:
        return {n: jax.tree.map(lambda x: x[i], res) for i, n in enumerate(named)}
    return res


def _resolve_case(c) -> DropCase:
    if isinstance(c, DropCase):
        return c
    if isinstance(c, str):
        if c.upper() not in PAPER_DROP_CASES:
            raise ValueError(f"unknown drop case {c!r}; the paper's cases are {list(PAPER_DROP_CASES)}")
        return PAPER_DROP_CASES[c.upper()]
    raise TypeError(f"a drop case must be a rom.DropCase or a name 'A'/'B'/'C', got {type(c).__name__}")


def _finite_max(x) -> float:
    x = np.asarray(x, float)
    return float(np.max(x[np.isfinite(x)])) if np.any(np.isfinite(x)) else float("nan")


def _report_failures(res: DropResult, throw: bool):
    ok = np.asarray(res.result == itg.RESULTS.successful)
    if not np.all(ok):
        n_bad = int(np.size(ok) - np.count_nonzero(ok))
        msg = (f"{n_bad} of {np.size(ok)} drop case(s) failed: the coupled contact Newton did not converge or the "
               f"state became non-finite (max iterations {int(np.max(np.asarray(res.newton_iterations)))}, "
               f"max residual {_finite_max(res.residual):.3g}, first failing step "
               f"{np.asarray(res.first_failure).ravel()[~ok.ravel()][:5].tolist()})")
        if throw:
            raise RuntimeError(msg)
        warnings.warn(msg, RuntimeWarning, stacklevel=3)


# ----------------------------------------------------------------------------- validity
def _local_ranges(validity) -> dict[str, tuple[float, float]]:
    """Find {dof: (lo, hi)} displacement ranges anywhere in a meta["validity"] record."""
    found: dict[str, tuple[float, float]] = {}

    def walk(node, key_hint=""):
        if isinstance(node, Mapping):
            for k, v in node.items():
                if isinstance(v, (list, tuple)) and len(v) == 2 and all(isinstance(x, (int, float)) for x in v) \
                        and ":" in str(k) and "load" not in key_hint and "force" not in key_hint:
                    found.setdefault(str(k), (float(min(v)), float(max(v))))
                elif isinstance(v, Mapping):
                    walk(v, key_hint + "/" + str(k).lower())

    walk(validity)
    return found


def check_drop_validity(model: ModalROM, result: DropResult, warn: bool = True) -> list[str]:
    """Warn when the drop's wheel displacements leave the static-test range of ``model.meta["validity"]``.

    Uses :func:`rom.check_validity` for the ``rom.validity_range`` format (q_min/q_max,
    y_min/y_max); other records with {dof: [lo, hi]} displacement ranges are
    checked locally.  Returns the messages.
    """
    q = np.asarray(result.q).reshape(-1, model.n_modes)
    y = q @ np.asarray(model.phi).T
    validity = model.meta.get("validity") or {}
    if "q_min" in validity or "y_min" in validity:
        from ._validity import check_validity

        msgs = check_validity(model, q, kind="q")
        if warn and msgs:
            warnings.warn("drop validity: the gear leaves the range its ROM was identified on: " + "; ".join(msgs),
                          UserWarning, stacklevel=3)
        return msgs
    ranges = _local_ranges(validity)
    msgs = []
    flat = y
    for dof, (lo, hi) in ranges.items():
        if dof not in model.dofs:
            continue
        col = flat[:, model.dof_index(dof)]
        ymin, ymax = float(np.min(col)), float(np.max(col))
        span = max(hi - lo, 1e-12)
        if ymin < lo - 1e-9 or ymax > hi + 1e-9:
            out_by = max(lo - ymin, ymax - hi)
            msgs.append(f"gear displacement at {dof} spans [{ymin * 1e3:.4g}, {ymax * 1e3:.4g}] mm, outside the "
                        f"static-test range [{lo * 1e3:.4g}, {hi * 1e3:.4g}] mm the ROM was identified on "
                        f"(by {out_by * 1e3:.4g} mm = {out_by / span:.2g} x the tested span): extrapolated")
    if warn and msgs:
        warnings.warn("drop validity: " + "; ".join(msgs), UserWarning, stacklevel=3)
    return msgs


# ----------------------------------------------------------------------------- sweep API
def drop_peak_outputs(params: DropRig, case: DropCase, settings: Optional[DropSettings] = None) -> dict:
    """Scalar peak outputs of one drop or a batch of drops, jit/vmap/grad-able (no histories kept).

    ``params`` is a :class:`DropRig` pytree (:func:`default_drop_params` gives the
    documented default), ``case`` a :class:`DropCase`.  Any leaf of either may carry a
    leading case axis (the same length for all that do): the batch then runs as one
    batch-native integration (cases on the arrays' last axis, several times faster
    than ``vmap`` over single cases, which also works) and every output has that axis.  Returns peak_tire_force_n,
    peak_acceleration_g, max_deflection_m, stroke_m (exact peaks over all steps),
    their ``*_smooth`` log-sum-exp versions (temperature ``settings.temperature``
    x M g / g / 0.01 m), energy_dissipated_j, energy_balance_error, and
    ``failed`` (1.0 where the contact solve failed; the other outputs are then
    not to be trusted), newton_iterations.
    """
    settings = settings or DropSettings()
    res = _batched(params, case, settings, record=False)
    p = res.peaks
    g = settings.g
    return {
        "peak_tire_force_n": p["tire_force"],
        "peak_acceleration_g": p["acceleration"] / g,
        "max_deflection_m": p["deflection"],
        "stroke_m": p["stroke"],
        "peak_tire_force_n_smooth": p["tire_force_smooth"],
        "peak_acceleration_g_smooth": p["acceleration_smooth"] / g,
        "max_deflection_m_smooth": p["deflection_smooth"],
        "energy_dissipated_j": p["energy_dissipated"],
        "energy_balance_error": p["energy_balance_error"],
        "failed": jnp.where(res.result == itg.RESULTS.successful, 0.0, 1.0),
        "newton_iterations": res.newton_iterations,
    }


def default_drop_params(model: Optional[ModalROM] = None, tire: Optional[Tire] = None) -> DropRig:
    """The documented default parameter pytree: the synthetic stand-in gear (:func:`synthetic_gear_rom`)
    or ``model``, with the Table 3 tire."""
    model = synthetic_gear_rom() if model is None else model
    return DropRig.from_model(model, tire or Tire.paper())


# ----------------------------------------------------------------------------- synthetic gear
def synthetic_gear_rom(nonlinear: bool = True, zeta: float = 0.02) -> ModalROM:
    """A SYNTHETIC STAND-IN gear ROM for development and tests (not identified from any test).

    Four modes at Table 1's first four frequencies (34.09, 78.52, 84.00, 137.81
    Hz), mass-normalised shapes at ``wheel:z`` and ``wheel:y`` chosen so the
    linear static flexibility at the wheel is 28.61 mm / 1000 N (Table 2);
    participation factors for a 6 kg gear.  ``nonlinear``: a conservative
    hardening quartic potential in mode 1 (stiffer by ~30 % at 0.2 m).  meta
    records the static-test range (Table 2: 0 .. -28.61 mm at wheel:z) for the
    validity guard.
    """
    f_hz = np.array([34.09, 78.52, 84.00, 137.81])
    omega = 2 * np.pi * f_hz
    flex = 28.61e-3 / 1000.0
    share = np.array([0.93, 0.015, 0.04, 0.015])  # share of the wheel:z flexibility per mode
    phi_z = np.sqrt(share * flex) * omega
    phi_y = np.array([0.25, 0.9, -0.3, 0.2])
    gear_mass = 6.0
    eff_share = np.array([0.45, 0.05, 0.12, 0.08])  # effective-mass fractions (sum < 1)
    part_z = np.sqrt(eff_share * gear_mass) * np.sign(phi_z)
    l = 4
    quartic = None
    if nonlinear:
        quartic = np.zeros(poly.n_quartic(l))
        quartic[0] = 1.2e5  # q1^4 coefficient: gamma_1 = 4 d q1^3
    meta = {
        "stand_in": "synthetic gear ROM for drop development (rom.synthetic_gear_rom); not a measured model",
        "participation_z": part_z.tolist(),
        "gear_mass_kg": gear_mass,
    }
    phi = np.stack([phi_z, phi_y])
    dofs = ("wheel:z", "wheel:y")
    if nonlinear:
        model = ModalROM.from_potential(omega, np.full(l, zeta), phi, dofs, None, quartic, meta=meta)
    else:
        model = ModalROM(omega, np.full(l, zeta), phi, dofs, meta=meta)
    # The static test's range (Table 2 loads, downward at wheel:z), from the linear static solution.
    loads = np.zeros((10, 2))
    loads[:, 0] = -np.arange(100.0, 1001.0, 100.0)
    q_static = (loads @ phi) / omega**2
    from ._validity import validity_range

    return model.with_meta(validity=validity_range(model, q=q_static, forces=loads,
                                                   label="synthetic stand-in of Table 2's static test"))


# ----------------------------------------------------------------------------- article helpers
def participation_from_article(article, model: ModalROM, n_candidates: Optional[int] = None) -> dict:
    """Participation factors Gamma = Phi_full^T M r (axes x, y, z) and the gear mass from a virtual article.

    Each ROM mode is matched to the article mode whose shape at the ROM's DOFs
    is closest (MAC, with a frequency penalty), sign aligned; returns
    {"participation_x", "participation_y", "participation_z", "gear_mass_kg"}
    ready for ``model.with_meta(**...)``.  (The article is a synthetic stand-in.)
    """
    m = np.asarray(article.mass_matrix())
    l = model.n_modes
    n = min(int(n_candidates or l + 6), int(article.n_free))
    omega_art, shapes = (np.asarray(a) for a in article.modes(n))
    phi_art = np.asarray(article.observation_matrix(model.dofs)) @ shapes
    phi_rom = np.asarray(model.phi)
    chosen, signs = [], []
    for j in range(l):
        a = phi_rom[:, j]
        macs = (phi_art.T @ a) ** 2 / (np.sum(phi_art**2, 0) * (a @ a) + 1e-300)
        score = macs - 0.5 * np.abs(omega_art - float(model.omega[j])) / float(model.omega[j])
        score[chosen] = -np.inf
        k = int(np.argmax(score))
        chosen.append(k)
        signs.append(float(np.sign(phi_art[:, k] @ a)) or 1.0)
    sel = shapes[:, chosen] * np.asarray(signs)
    out = {}
    for axis in "xyz":
        r = np.asarray(article.rigid_translation(axis))
        out[f"participation_{axis}"] = (sel.T @ m @ r).tolist()
        if axis == "z":
            out["gear_mass_kg"] = float(r @ m @ r)
    return out


# ----------------------------------------------------------------------------- reports
def drop_summary(result: DropResult, case: Optional[DropCase] = None, histories: bool = False,
                 max_points: int = 1000) -> dict:
    """JSON-able scalars (SI units plus g / mm conveniences) of one unbatched DropResult."""
    p = {k: float(v) for k, v in result.peaks.items()}
    g = result.g
    out = {
        "status": "ok" if bool(result.succeeded) else str(result.result).split("<")[-1].rstrip(">") or "failed",
        "succeeded": bool(result.succeeded),
        "contact_velocity_m_s": float(result.contact_velocity),
        "peak_acceleration_g": p["acceleration"] / g,
        "peak_acceleration_g_smooth": p["acceleration_smooth"] / g,
        "peak_load_factor": p["load_factor"],
        "peak_tire_force_n": p["tire_force"],
        "peak_tire_force_n_smooth": p["tire_force_smooth"],
        "max_deflection_mm": 1e3 * p["deflection"],
        "max_stroke_mm": 1e3 * p["stroke"],
        "rebound_height_mm": 1e3 * p.get("rebound_height", float("nan")),
        "rebound_velocity_m_s": p.get("rebound_velocity", float("nan")),
        "energy_initial_j": p["energy_initial"],
        "energy_absorbed_tire_j": p["energy_absorbed_tire"],
        "energy_dissipated_j": p["energy_dissipated"],
        "energy_dissipated_modal_damping_j": p["energy_dissipated_damping"],
        "energy_dissipated_lateral_scrub_j": p["energy_dissipated_lateral"],
        "energy_balance_error_pct": 100.0 * p["energy_balance_error"],
        "newton_iterations_max": int(result.newton_iterations),
        "newton_residual_max": float(result.residual),
        "first_failure_step": int(result.first_failure),
    }
    for k in ("effective_mass", "limit_load_factor"):
        if k in p:
            out[k] = p[k]
    if case is not None:
        out["case"] = case.to_dict()
    if histories and result.t.shape[0]:
        stride = max(1, int(np.ceil(result.t.shape[0] / max_points)))
        out["histories"] = {
            name: np.asarray(getattr(result, name))[::stride].tolist()
            for name in ("t", "mass_displacement", "mass_velocity", "mass_acceleration", "accelerometer_g",
                         "tire_normal_force",
                         "tire_lateral_force", "gear_deflection", "wheel_vertical_position", "wheel_lateral_position")
        }
        out["histories"]["units"] = "SI (s, m, m/s, m/s^2, N), accelerometer_g in g; time from touchdown"
    return out


def index_result(result: DropResult, i: int) -> DropResult:
    """Case i of a batched DropResult."""
    return jax.tree.map(lambda x: x[i], result)
