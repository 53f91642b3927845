"""Scenarios owned by the sweep package: a free ROM simulation and an analytic SDOF drop.

Both are pure functions ``params -> dict of outputs + "failed"``, vmappable and
differentiable, so they exercise the whole sweep machinery.

* :func:`sdof_drop_outputs` -- **analytic stand-in** for a drop test, not the
  paper's gear model: a rigid mass m released from height h (free fall,
  contact velocity v0 = sqrt(2 g h)) lands on one Kelvin-Voigt element
  (stiffness k = series(tire, gear), damping c).  During contact
  m x'' + c x' + k x = m g, x(0) = 0, x'(0) = v0; the load F = k x + c x' has a
  closed form and its first maximum is found from F'(t) = 0 in closed form.
  Defaults (:func:`sdof_drop_base`) come from the seed's Tables 2-4 (case A
  mass and height; tire 75 kN/m, 175 N s/m; gear 1000 N / 28.61 mm).
  Overdamped elements (zeta >= 1) and non-physical samples (m, k <= 0,
  h < 0, c < 0) are flagged ``failed``.
* :class:`FreeScenario` -- a :class:`rom.ModalROM` simulated from rest under a
  half-sine force pulse at one DOF; params ``{omega, zeta, cubic, amplitude}``
  (cubic may be None for a linear model); outputs the peak and final
  displacement at the observed DOF and the peak modal velocity norm; the solver's
  ``result`` sets ``failed``.
"""

from __future__ import annotations

import warnings
from typing import TYPE_CHECKING, Any

import equinox as eqx
import jax.numpy as jnp
import numpy as np

import integrators as itg

from .._model import ModalROM
from .._simulate import simulate

if TYPE_CHECKING:
    from .._drop import DropCase

GRAVITY = 9.80665


def sdof_drop_base(case: str = "A") -> dict:
    """Nominal parameters of the analytic SDOF drop stand-in from the seed tables.  ``mass`` is Table 4's whole
    equivalent mass (the stand-in keeps the earlier one-leg reading; the coupled drop's Table 4 cases carry
    ``mass_share`` = :data:`rom.PAPER_MASS_SHARE` instead)."""
    from .._data import seed_data

    d = seed_data("landing_gear")
    cases = d["drop_cases"]
    if case not in cases["name"]:
        raise ValueError(f"case must be one of {cases['name']}, got {case!r}")
    i = cases["name"].index(case)
    st = d["static_test"]
    # Least-squares line through the origin of Table 2: the gear's linear stiffness.
    f = np.asarray(st["load_n"], float)
    u = np.asarray(st["displacement_mm"], float) / 1000
    gear_k = float(f @ f / (f @ u))
    return {
        "mass": float(cases["equivalent_mass_kg"][i]),
        "height": float(cases["height_m"][i]),
        "tire_stiffness": float(d["tire"]["vertical_stiffness_n_per_m"]),
        "tire_damping": float(d["tire"]["damping_n_s_per_m"]),
        "gear_stiffness": gear_k,
    }


def _first_root(a, b):
    """Smallest theta >= 0 with a cos(theta) + b sin(theta) = 0 (theta in [0, pi))."""
    return jnp.mod(jnp.arctan2(b, a) + jnp.pi / 2, jnp.pi)


def sdof_drop_outputs(params: dict) -> dict:
    """Closed-form peak load of the SDOF drop stand-in (see the module docstring)."""
    m = jnp.asarray(params["mass"])
    h = jnp.asarray(params["height"])
    kt, kg = jnp.asarray(params["tire_stiffness"]), jnp.asarray(params["gear_stiffness"])
    c = jnp.asarray(params["tire_damping"])
    g = jnp.asarray(params.get("gravity", GRAVITY))
    bad = (m <= 0) | (h < 0) | (kt <= 0) | (kg <= 0) | (c < 0)
    # Keep the arithmetic finite for flagged samples; their outputs are discarded.
    m_, kt_, kg_ = jnp.where(m > 0, m, 1.0), jnp.where(kt > 0, kt, 1.0), jnp.where(kg > 0, kg, 1.0)
    h_, c_ = jnp.maximum(h, 0.0), jnp.maximum(c, 0.0)
    k = kt_ * kg_ / (kt_ + kg_)
    w = jnp.sqrt(k / m_)
    zeta = c_ / (2 * m_ * w)
    bad = bad | (zeta >= 1)
    z = jnp.minimum(zeta, 0.999)
    wd = w * jnp.sqrt(1 - z * z)
    v0 = jnp.sqrt(2 * g * h_)
    xs = m_ * g / k
    # x = xs + e^{-z w t} (A cos + B sin);  x' = e^{..}(C cos + D sin);  F = k xs + e^{..}(P cos + Q sin)
    A = -xs
    B = (v0 - z * w * xs) / wd
    C = B * wd - z * w * A
    D = -A * wd - z * w * B
    P = k * A + c_ * C
    Q = k * B + c_ * D
    E = Q * wd - z * w * P  # F' = e^{..}(E cos + G sin)
    G = -P * wd - z * w * Q

    def force(theta):
        t = theta / wd
        return k * xs + jnp.exp(-z * w * t) * (P * jnp.cos(theta) + Q * jnp.sin(theta))

    th1 = _first_root(E, G)
    # E > 0: the load rises from F(0) = c v0 to its first maximum at th1; otherwise F(0) is the peak
    # unless the load recovers (next extremum) before lift-off.
    f0 = c_ * v0
    f1 = force(th1)
    f2 = force(th1 + jnp.pi)
    peak = jnp.where(E > 0, jnp.maximum(f1, f0), jnp.where(f1 > 0, jnp.maximum(f0, f2), f0))
    thx = _first_root(C, D)
    x_max = xs + jnp.exp(-z * w * thx / wd) * (A * jnp.cos(thx) + B * jnp.sin(thx))
    return {
        "peak_load_n": peak,
        "peak_load_factor": peak / (m_ * g),
        "max_compression_m": x_max,
        "contact_velocity_m_s": v0,
        "failed": bad,
    }


def default_free_model() -> ModalROM:
    """A 2-mode stand-in ROM (gear-like: 34.09 and 78.52 Hz, 2 % damping, hardening cubic)."""
    omega = 2 * np.pi * np.array([34.09, 78.52])
    phi = np.array([[0.08, 0.03], [0.05, -0.06]])
    cubic = np.zeros((2, 4))
    cubic[0, 0] = 2.0e7  # b^1_111 q1^3
    cubic[1, 3] = 1.0e7  # b^2_222 q2^3
    return ModalROM(omega, [0.02, 0.02], phi, ("wheel:z", "s01:z"), cubic=cubic,
                    meta={"note": "synthetic stand-in for sweep tests"})


class FreeScenario(eqx.Module):
    """Free simulation of a ModalROM under a half-sine pulse; callable params -> outputs.

    ``params``: {"omega": (l,), "zeta": (l,), "cubic": (l, nc) or None, "amplitude": N};
    optional "quadratic", "phi", "pulse_duration" (s).  Outputs at ``observe`` DOF.
    """

    phi: jnp.ndarray
    dofs: tuple = eqx.field(static=True)
    force_index: int = eqx.field(static=True)
    observe_index: int = eqx.field(static=True)
    dt: float = eqx.field(static=True)
    n_samples: int = eqx.field(static=True)
    substeps: int = eqx.field(static=True)
    method: str = eqx.field(static=True)

    def __init__(self, model: ModalROM, force_dof=None, observe_dof=None, dt=2.5e-4, duration=0.1,
                 substeps=1, method="cacciola-muscolino"):
        self.phi = model.phi
        self.dofs = model.dofs
        self.force_index = model.dof_index(force_dof or model.dofs[0])
        self.observe_index = model.dof_index(observe_dof or model.dofs[0])
        if not dt > 0 or not duration > dt:
            raise ValueError(f"need dt > 0 and duration > dt (s), got dt={dt}, duration={duration}")
        self.dt = float(dt)
        self.n_samples = int(round(duration / dt)) + 1
        self.substeps = int(substeps)
        self.method = method

    @staticmethod
    def base(model: ModalROM, amplitude=100.0, pulse_duration=0.01) -> dict:
        return {"omega": model.omega, "zeta": model.zeta, "cubic": model.cubic, "quadratic": model.quadratic,
                "amplitude": jnp.asarray(float(amplitude)), "pulse_duration": jnp.asarray(float(pulse_duration))}

    def forces(self, amplitude, pulse_duration):
        t = jnp.arange(self.n_samples) * self.dt
        pulse = jnp.where(t <= pulse_duration, amplitude * jnp.sin(jnp.pi * t / pulse_duration), 0.0)
        return jnp.zeros((self.n_samples, len(self.dofs))).at[:, self.force_index].set(pulse)

    def __call__(self, params: dict) -> dict:
        model = ModalROM(params["omega"], params["zeta"], params.get("phi", self.phi), self.dofs,
                         quadratic=params.get("quadratic"), cubic=params.get("cubic"))
        f = self.forces(params["amplitude"], params.get("pulse_duration", 0.01))
        resp = simulate(model, f, self.dt, substeps=self.substeps, method=self.method, throw=False, checkpoint=True)
        y = resp.y[:, self.observe_index]
        return {
            "peak_displacement": jnp.max(jnp.abs(y)),
            "final_displacement": y[-1],
            "peak_modal_velocity": jnp.max(jnp.linalg.norm(resp.v, axis=1)),
            "failed": resp.solution.result != itg.RESULTS.successful,
        }


# ---------------------------------------------------------------------------
# Scenarios of the other models (drop: issue 6, gust: issue 7), adapted to the sweep form.

DROP_SWEEP_SETTINGS: dict[str, Any] = dict(duration=0.15, dt=1e-3, save_every=10, rtol=1e-8)
"""Coarse drop settings for peak-load sweeps: 150 steps of 1 ms from touchdown.  The scheme is
second order from touchdown: on the synthetic gear the peak tire force is within about 2e-5 of
the dt -> 0 limit (benchmarks/sweep.py), far below the input scatter; the Newton tolerance 1e-8
is far below that too (the default 1e-11 only costs extra iterations here).  The horizon covers
the compression phase (the peak tire force of 512 LHS cases of A and B with 3-10 %
mass/height/tire/frequency scatter equals that of a 0.2 s horizon exactly), not the rebound --
use longer settings for rebound or energy outputs."""


def drop_scenario(model=None, case: str | DropCase = "A", settings=None, tire=None):
    """(scenario_fn, base) for the landing-gear drop of :func:`rom.drop_peak_outputs`.

    base = {"rig": DropRig, "case": DropCase, "gear": {"stiffness_factor": 1.0}}: sample e.g. "case.mass",
    "case.height", "case.attitude_deg", "rig.tire.vertical_stiffness",
    "rig.tire.vertical_damping", "gear.stiffness_factor", "rig.zeta", "rig.omega", "rig.cubic".
    ``gear.stiffness_factor`` k is the physical perturbation of the gear's stiffness: omega^2, a and b all
    scale by k (:func:`rom._drop.scale_stiffness`), keeping the balance of linear and nonlinear stiffness;
    ``rig.omega`` alone (a and b fixed) changes that balance and is kept only as a settable path.
    ``model`` defaults to the synthetic stand-in gear (:func:`rom.synthetic_gear_rom`);
    ``case`` a Table 4 name or a :class:`rom.DropCase`.
    """
    from .. import _drop

    settings = settings if settings is not None else _drop.DropSettings(**DROP_SWEEP_SETTINGS)
    if isinstance(settings, dict):
        settings = _drop.DropSettings(**settings)
    if isinstance(case, str):
        if case not in _drop.PAPER_DROP_CASES:
            raise ValueError(f"case must be one of {sorted(_drop.PAPER_DROP_CASES)} or a DropCase, got {case!r}")
        case = _drop.PAPER_DROP_CASES[case]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # the massless-gear note of DropRig.from_model
        rig = _drop.default_drop_params(model, tire)

    def drop(params):
        rig_k = _drop.scale_stiffness(params["rig"], params["gear"]["stiffness_factor"])
        return _drop.drop_peak_outputs(rig_k, params["case"], settings)

    # drop_peak_outputs takes a batch as it is (cases on the arrays' last axis inside): the sweep
    # runner hands it whole chunks instead of vmapping single cases, 64 cases at a time per device
    # (a step where one case needs more Newton iterations costs the whole slice: small slices pay
    # less; 64 was fastest of 32/64/128 on the 2-core CPU).
    drop.batch_native = True
    drop.preferred_chunk = 64
    return drop, {"rig": rig, "case": case, "gear": {"stiffness_factor": jnp.asarray(1.0)}}


def gust_scenario(wing=None, gradient_length_m=30.0, amplitude=1.0, speed_m_s=25.0, setup=None):
    """(scenario_fn, base) for the 1-cosine gust encounter of ``rom._gust.gust_peak_outputs`` (issue 7).

    base = {"wing": ModalROM, "case": GustCase}: sample e.g. "case.gradient_length_m",
    "case.speed_m_s", "case.amplitude", "wing.omega", "wing.zeta".  ``wing`` defaults to the
    synthetic stand-in wing (``rom.aero.standin_wing_rom``); ``failed`` = not converged.
    """
    from .. import _gust

    if wing is None:
        from ..aero._wing_standin import standin_wing_rom

        wing = standin_wing_rom()
    setup = _gust.GustSetup() if setup is None else setup
    case = _gust.GustCase(jnp.asarray(float(gradient_length_m)), jnp.asarray(float(amplitude)),
                          jnp.asarray(float(speed_m_s)))

    def gust(params):
        out = dict(_gust.gust_peak_outputs(params["wing"], params["case"], setup))
        out["failed"] = ~jnp.asarray(out.pop("converged"), bool)
        return out

    return gust, {"wing": wing, "case": case}
