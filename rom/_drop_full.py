"""Full-order drop of a virtual gear article: the reference for the ROM drop (same rig, tire, mass).

STAND-IN: the article is a synthetic FE model (``rom.articles``), so this is a
ROM-vs-full-order check, not a comparison with the paper's (unpublished) drop tests.

Equations in x = [Z, u] (u: the article's free DOFs relative to the clamp,
which moves with the mass; e_*: selectors of the wheel DOFs; r_Z = cos(theta)
r_z + sin(theta) r_x the rigid vertical translation in gear axes):

    M_tot Z'' + L . u''                                  = -M_tot g + F_n (+ lift)
    L Z''     + (M_g + M_w) u'' + C u' + f_int(u)       = -g L + e_Z F_n + e_Y F_lat,
    L = M_g r_Z + m_w e_Z,  M_tot = M + r_z^T M_g r_z + m_w,

the same assembly as :mod:`rom._drop` with Phi = I.  Time stepping: Newmark
average acceleration (trapezoidal, order 2, no numerical damping) with Newton
on [Z1, u1] (Jacobian by forward-mode AD of the residual, i.e. the exact
tangent stiffness and contact derivatives); modal damping ``zeta`` on all FE
modes (``article.damping_matrix``).
"""

from __future__ import annotations

from typing import Optional

import jax
import jax.numpy as jnp
import numpy as np

import integrators as itg

from ._drop import (
    G_STANDARD,
    PAPER_DROP_CASES,
    DropCase,
    DropResult,
    DropSettings,
    drop_test,
    participation_from_article,
)
from ._tire import Tire

ROM_DOFS = ("wheel:x", "wheel:y", "wheel:z", "wheel:rx", "wheel:ry", "wheel:rz")


def _selector(article, name, n):
    e = np.zeros(n)
    e[article.dof_index(name)] = 1.0
    return e


def full_order_drop(article, case: DropCase, tire: Optional[Tire] = None, *, zeta: float = 0.02,
                    n_damped_modes: Optional[int] = None, settings: Optional[DropSettings] = None,
                    rtol: float = 1e-10, max_iterations: int = 25) -> DropResult:
    """Drop the full-order article (synthetic stand-in) with the tire and mass of ``case``."""
    tire = Tire.paper() if tire is None else tire
    settings = settings or DropSettings()
    m_g = jnp.asarray(article.mass_matrix())
    n = m_g.shape[0]
    c_g = jnp.asarray(article.damping_matrix(zeta, n_damped_modes))
    e = {c: _selector(article, f"wheel:{c}", n) for c in ("x", "y", "z", "rx", "ry", "rz")}
    r_x = np.asarray(article.rigid_translation("x"))
    r_z = np.asarray(article.rigid_translation("z"))
    th = np.deg2rad(float(case.attitude_deg))
    e_vert = np.cos(th) * e["z"] + np.sin(th) * e["x"]
    e_long = np.cos(th) * e["x"] - np.sin(th) * e["z"]
    e_lat = e["y"]
    r_vert = np.cos(th) * r_z + np.sin(th) * r_x
    m_w, i_xx, i_zz = float(tire.mass), float(tire.inertia_xx), float(tire.inertia_zz)
    m_wheel = m_w * (np.outer(e["x"], e["x"]) + np.outer(e["y"], e["y"]) + np.outer(e["z"], e["z"])) \
        + i_xx * (np.outer(e["rx"], e["rx"]) + np.outer(e["ry"], e["ry"])) + i_zz * np.outer(e["rz"], e["rz"])
    gear_mass = float(r_z @ np.asarray(m_g) @ r_z)
    coupling = np.asarray(m_g) @ r_vert + m_w * e_vert
    m_total = float(case.mass) + gear_mass + m_w
    lift = float(case.lift_factor) * float(case.mass) * settings.g
    big_m = jnp.asarray(np.block([[np.array([[m_total]]), coupling[None, :]],
                                  [coupling[:, None], np.asarray(m_g) + m_wheel]]))
    e_vert_j, e_long_j, e_lat_j = (jnp.asarray(v) for v in (e_vert, e_long, e_lat))
    coupling_j = jnp.asarray(coupling)
    g = settings.g
    dt = settings.dt
    v_fwd = float(case.forward_speed)

    def forces(x, v):
        tau = -(x[0] + e_vert_j @ x[1:])
        tau_dot = -(v[0] + e_vert_j @ v[1:])
        fn = tire.normal_force(tau, tau_dot)
        fl = tire.lateral_force(e_lat_j @ v[1:], v_fwd + e_long_j @ v[1:], fn)
        return tau, fn, fl

    def external(x, v):
        _, fn, fl = forces(x, v)
        top = -m_total * g + lift + fn
        rest = -g * coupling_j + e_vert_j * fn + e_lat_j * fl
        return jnp.concatenate([top[None], rest])

    def internal(x, v):
        return jnp.concatenate([jnp.zeros(1), c_g @ v[1:] + article.internal_force(x[1:])])

    def kin(x1, x0, v0, a0):
        a1 = 4.0 / dt**2 * (x1 - x0 - dt * v0) - a0
        v1 = v0 + 0.5 * dt * (a0 + a1)
        return v1, a1

    def residual(x1, x0, v0, a0):
        v1, a1 = kin(x1, x0, v0, a0)
        return (big_m @ a1 + internal(x1, v1) - external(x1, v1)) / m_total

    v_init = jnp.zeros(n + 1).at[0].set(-jnp.sqrt(2 * g * float(case.height)))
    x_init = jnp.zeros(n + 1)
    a_init = jnp.linalg.solve(big_m, external(x_init, v_init) - internal(x_init, v_init))

    def step(carry, _):
        x0, v0, a0 = carry

        def cond(c):
            _, it, done = c
            return (it < max_iterations) & ~done

        def body(c):
            x, it, _ = c
            r = residual(x, x0, v0, a0)
            jac = jax.jacfwd(residual)(x, x0, v0, a0)
            dx = jnp.linalg.solve(jac, r)
            x = x - dx
            return x, it + 1, jnp.linalg.norm(dx) <= rtol * (jnp.linalg.norm(x) + 1e-3)

        guess = x0 + dt * v0 + 0.5 * dt**2 * a0
        x1, it, conv = jax.lax.while_loop(cond, body, (guess, jnp.array(0), jnp.array(False)))
        v1, a1 = kin(x1, x0, v0, a0)
        _, fn, fl = forces(x1, v1)
        out = (x1[0], v1[0], a1[0], fn, fl, e_vert_j @ x1[1:], x1[0] + e_vert_j @ x1[1:], e_lat_j @ x1[1:],
               it, conv, jnp.linalg.norm(residual(x1, x0, v0, a0)))
        return (x1, v1, a1), out

    @jax.jit
    def run(x_init, v_init, a_init):
        def block(carry, _):
            carry, outs = jax.lax.scan(step, carry, None, length=settings.save_every)
            last = jax.tree.map(lambda o: o[-1], outs[:8])
            stats = (jnp.max(outs[8]), jnp.all(outs[9]), jnp.max(outs[10]), jnp.max(outs[3]), jnp.max(outs[2]),
                     jnp.max(outs[5]), jnp.min(outs[0]))
            return carry, (last, stats)

        _, (hist, stats) = jax.lax.scan(block, (x_init, v_init, a_init), None, length=settings.n_saves)
        return hist, stats

    hist, stats = run(x_init, v_init, a_init)
    z, zd, az, fn, fl, defl, wz, wy = (np.asarray(h) for h in hist)
    its, conv, res, fn_max, az_max, defl_max, z_min = (np.asarray(s) for s in stats)
    _, fn0, fl0 = forces(x_init, v_init)
    cat = lambda a, b: np.concatenate([[float(a)], b])  # noqa: E731
    t = np.arange(settings.n_saves + 1) * settings.dt * settings.save_every
    ok = bool(np.all(conv))
    first = int(np.argmax(~conv)) * settings.save_every if not ok else -1
    peaks = {"tire_force": float(max(fn_max.max(), float(fn0))), "acceleration": float(max(az_max.max(), float(a_init[0]))),
             "deflection": float(max(defl_max.max(), 0.0)), "stroke": float(-min(z_min.min(), 0.0))}
    peaks["load_factor"] = (peaks["acceleration"] + g) / g
    return DropResult(
        t=t, mass_displacement=cat(0.0, z), mass_velocity=cat(v_init[0], zd), mass_acceleration=cat(a_init[0], az),
        tire_normal_force=cat(fn0, fn), tire_lateral_force=cat(fl0, fl), gear_deflection=cat(0.0, defl),
        wheel_vertical_position=cat(0.0, wz), wheel_lateral_position=cat(0.0, wy), q=np.zeros((t.size, 0)),
        energy={}, peaks=peaks, contact_velocity=float(-v_init[0]),
        result=itg.RESULTS.successful if ok else itg.RESULTS.newton_not_converged,
        newton_iterations=int(its.max()), residual=float(res.max()), first_failure=first, g=g)


def article_drop_rom(article, n_modes: int = 4, zeta: float = 0.02, nonlinear: bool = True):
    """A gear ROM of the article (STEP nonlinear or exact linear modes) at the wheel DOFs, with participation."""
    rom_model = None
    if nonlinear and hasattr(article, "step_rom"):
        try:
            rom_model = article.step_rom(n_modes, ROM_DOFS, zeta)
        except ImportError:  # the STEP module is not there yet: linear modes
            rom_model = None
    if rom_model is None:
        rom_model = article.modal_rom(n_modes, ROM_DOFS, zeta)
    return rom_model.with_meta(**participation_from_article(article, rom_model))


def compare_with_full_order(article=None, model=None, cases=None, tire: Optional[Tire] = None, *,
                            quick: bool = True, zeta: float = 0.02, settings: Optional[DropSettings] = None) -> dict:
    """ROM vs full-order peaks for the paper's cases: {case: {..._rom, ..._full, ..._error_pct}}.

    ``model`` defaults to :func:`article_drop_rom` (4 modes); a model without
    participation factors gets them from the article.  ``quick`` simulates
    0.2 s (the first impact, where the peaks are) at dt = 1e-4 s.
    """
    import warnings

    if article is None:
        from .articles import landing_gear_article

        article = landing_gear_article()
    if model is None:
        model = article_drop_rom(article, zeta=zeta)
    elif "participation_z" not in model.meta:
        model = model.with_meta(**participation_from_article(article, model))
    settings = settings or (DropSettings(duration=0.2, dt=1e-4, save_every=5) if quick
                            else DropSettings(duration=0.5, dt=5e-5, save_every=10))
    cases = cases or dict(PAPER_DROP_CASES)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        roms = drop_test(model, cases, tire, settings=settings, check=False)
    out = {}
    for name, case in cases.items():
        full = full_order_drop(article, case, tire, zeta=zeta, settings=settings)
        r = roms[name]
        rec = {"rom": r, "full": full}
        for key, label in (("acceleration", "peak_acceleration"), ("tire_force", "peak_tire_force"),
                           ("deflection", "max_deflection")):
            a, b = float(r.peaks[key]), float(full.peaks[key])
            rec[f"{label}_rom"] = a
            rec[f"{label}_full"] = b
            rec[f"{label}_error_pct"] = 100.0 * abs(a - b) / max(abs(b), 1e-12)
        rec["full_order_succeeded"] = bool(full.succeeded)
        out[name] = rec
    return out
