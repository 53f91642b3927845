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
on [Z1, u1] (modified Newton: the article's tangent stiffness and the contact
derivatives at the step's first iterate, reused); modal damping ``zeta`` on
all FE modes (``article.damping_matrix``).
"""

from __future__ import annotations

from typing import Any, Optional, cast

import equinox as eqx
import jax
import jax.numpy as jnp
import jax.scipy.linalg as jsl
import numpy as np

import integrators as itg

from ._drop import (
    PAPER_DROP_CASES,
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


def full_order_drop(article, case, tire: Optional[Tire] = None, *, zeta: float = 0.02,
                    n_damped_modes: Optional[int] = None, settings: Optional[DropSettings] = None,
                    rtol: float = 1e-10, max_iterations: int = 25):
    """Drop the full-order article (synthetic stand-in) with the tire and mass of ``case``.

    ``case``: a DropCase or a dict name -> DropCase (all run in one vmapped, cached compilation;
    returns a dict of DropResults then).
    """
    tire = Tire.paper() if tire is None else tire
    settings = settings or DropSettings()
    named = isinstance(case, dict)
    cases = list(case.values()) if named else [case]
    m_g = jnp.asarray(article.mass_matrix())
    c_g = jnp.asarray(article.damping_matrix(zeta, n_damped_modes))
    n = m_g.shape[0]
    sel = jnp.asarray(np.stack([_selector(article, f"wheel:{c}", n) for c in ("x", "y", "z", "rx", "ry", "rz")]))
    rig = jnp.stack([jnp.asarray(article.rigid_translation("x")), jnp.asarray(article.rigid_translation("z"))])
    arr = lambda f: jnp.asarray([float(getattr(c, f)) for c in cases])  # noqa: E731
    case_arrays = {f: arr(f) for f in ("mass", "height", "attitude_deg", "forward_speed", "lift_factor")}
    case_arrays["mass"] = jnp.asarray([float(c.carried_mass) for c in cases])  # the modelled leg's share
    hist, stats, init = _full_run(article, tire, m_g, c_g, sel, rig, case_arrays, settings, float(rtol),
                                  int(max_iterations))
    results = [_full_result(jax.tree.map(lambda x: np.asarray(x[i]), hist),
                            jax.tree.map(lambda x: np.asarray(x[i]), stats),
                            jax.tree.map(lambda x: np.asarray(x[i]), init), settings) for i in range(len(cases))]
    if named:
        return dict(zip(case.keys(), results))
    return results[0]


@eqx.filter_jit
def _full_run(article, tire, m_g, c_g, sel, rig, case_arrays, settings, rtol, max_iterations):
    return jax.vmap(lambda c: _full_one(article, tire, m_g, c_g, sel, rig, c, settings, rtol, max_iterations))(
        case_arrays)


def _full_one(article, tire, m_g, c_g, sel, rig, case, settings, rtol, max_iterations):
    n = m_g.shape[0]
    e = dict(zip(("x", "y", "z", "rx", "ry", "rz"), sel))
    r_x, r_z = rig
    th = jnp.deg2rad(case["attitude_deg"])
    e_vert = jnp.cos(th) * e["z"] + jnp.sin(th) * e["x"]
    e_long = jnp.cos(th) * e["x"] - jnp.sin(th) * e["z"]
    e_lat = e["y"]
    r_vert = jnp.cos(th) * r_z + jnp.sin(th) * r_x
    m_w, i_xx, i_zz = tire.mass, tire.inertia_xx, tire.inertia_zz
    m_wheel = m_w * (jnp.outer(e["x"], e["x"]) + jnp.outer(e["y"], e["y"]) + jnp.outer(e["z"], e["z"])) \
        + i_xx * (jnp.outer(e["rx"], e["rx"]) + jnp.outer(e["ry"], e["ry"])) + i_zz * jnp.outer(e["rz"], e["rz"])
    gear_mass = r_z @ m_g @ r_z
    coupling = m_g @ r_vert + m_w * e_vert
    m_total = case["mass"] + gear_mass + m_w
    g = settings.g
    dt = settings.dt
    lift = case["lift_factor"] * case["mass"] * g
    big_m = jnp.concatenate([jnp.concatenate([m_total[None], coupling])[None],
                             jnp.concatenate([coupling[:, None], m_g + m_wheel], axis=1)])

    def forces(x, v, touchdown=False):
        tau = -(x[0] + e_vert @ x[1:])
        tau_dot = -(v[0] + e_vert @ v[1:])
        # At touchdown (tau = 0, entering) the force is the law's right limit (see Tire.touchdown_force).
        fn = tire.touchdown_force(tau_dot) if touchdown else tire.normal_force(tau, tau_dot)
        fl = tire.lateral_force(e_lat @ v[1:], case["forward_speed"] + e_long @ v[1:], fn)
        return tau, fn, fl

    def external(x, v, touchdown=False):
        _, fn, fl = forces(x, v, touchdown)
        top = -m_total * g + lift + fn
        rest = -g * coupling + e_vert * fn + e_lat * fl
        return jnp.concatenate([top[None], rest])

    def internal(x, v):
        return jnp.concatenate([jnp.zeros(1, x.dtype), c_g @ v[1:] + article.internal_force(x[1:])])

    def kin(x1, x0, v0, a0):
        a1 = 4.0 / dt**2 * (x1 - x0 - dt * v0) - a0
        v1 = v0 + 0.5 * dt * (a0 + a1)
        return v1, a1

    def residual(x1, x0, v0, a0):
        v1, a1 = kin(x1, x0, v0, a0)
        return (big_m @ a1 + internal(x1, v1) - external(x1, v1)) / m_total

    v_init = jnp.zeros(n + 1).at[0].set(-jnp.sqrt(2 * g * case["height"]))
    x_init = jnp.zeros(n + 1)
    a_init = jnp.linalg.solve(big_m, external(x_init, v_init, touchdown=True) - internal(x_init, v_init))

    def step(carry, _):
        x0, v0, a0 = carry

        def jacobian(x):
            # Mass/damping/tangent blocks in closed form; the contact part by forward AD of the cheap
            # external-force function alone.
            k_t = article.tangent_stiffness(x[1:])
            inner = jnp.zeros((n + 1, n + 1)).at[1:, 1:].set(2.0 / dt * c_g + k_t)
            ext = jax.jacfwd(lambda xx: external(xx, kin(xx, x0, v0, a0)[0]))(x)
            return (4.0 / dt**2 * big_m + inner - ext) / m_total

        def cond(c):
            _, it, done, _ = c
            return (it < max_iterations) & ~done

        def body(c):
            # Modified Newton: the Jacobian of the step's first iterate, reused.
            x, it, _, lu = c
            r = residual(x, x0, v0, a0)
            dx = jsl.lu_solve(lu, r)
            x = x - dx
            return x, it + 1, jnp.linalg.norm(dx) <= rtol * (jnp.linalg.norm(x) + 1e-3), lu

        guess = x0 + dt * v0 + 0.5 * dt**2 * a0
        lu = jsl.lu_factor(jacobian(guess))
        x1, it, conv, _ = jax.lax.while_loop(cond, body, (guess, jnp.array(0), jnp.array(False), lu))
        v1, a1 = kin(x1, x0, v0, a0)
        _, fn, fl = forces(x1, v1)
        out = (x1[0], v1[0], a1[0], fn, fl, e_vert @ x1[1:], x1[0] + e_vert @ x1[1:], e_lat @ x1[1:],
               it, conv, jnp.linalg.norm(residual(x1, x0, v0, a0)))
        return (x1, v1, a1), out

    def block(carry, _):
        carry, outs = jax.lax.scan(step, carry, None, length=settings.save_every)
        last = jax.tree.map(lambda o: o[-1], outs[:8])
        stats = (jnp.max(outs[8]), jnp.all(outs[9]), jnp.max(outs[10]), jnp.max(outs[3]), jnp.max(outs[2]),
                 jnp.max(outs[5]), jnp.min(outs[0]))
        return carry, (last, stats)

    _, (hist, stats) = jax.lax.scan(block, (x_init, v_init, a_init), None, length=settings.n_saves)
    _, fn0, fl0 = forces(x_init, v_init, touchdown=True)
    return hist, stats, (v_init[0], a_init[0], fn0, fl0)


def _full_result(hist, stats, init, settings) -> DropResult:
    z, zd, az, fn, fl, defl, wz, wy = hist
    its, conv, res, fn_max, az_max, defl_max, z_min = stats
    v0, a0, fn0, fl0 = (float(x) for x in init)
    g = settings.g
    cat = lambda a, b: np.concatenate([[float(a)], b])  # noqa: E731
    t = np.arange(settings.n_saves + 1) * settings.dt * settings.save_every
    ok = bool(np.all(conv))
    first = int(np.argmax(~conv)) * settings.save_every if not ok else -1
    peaks = {"tire_force": float(max(fn_max.max(), fn0)), "acceleration": float(max(az_max.max(), a0)),
             "deflection": float(max(defl_max.max(), 0.0)), "stroke": float(-min(z_min.min(), 0.0))}
    peaks["load_factor"] = (peaks["acceleration"] + g) / g
    return DropResult(
        t=t, mass_displacement=cat(0.0, z), mass_velocity=cat(v0, zd), mass_acceleration=cat(a0, az),
        tire_normal_force=cat(fn0, fn), tire_lateral_force=cat(fl0, fl), gear_deflection=cat(0.0, defl),
        wheel_vertical_position=cat(0.0, wz), wheel_lateral_position=cat(0.0, wy), q=np.zeros((t.size, 0)),
        energy={}, peaks=peaks, contact_velocity=-v0,
        result=itg.RESULTS.successful if ok else itg.RESULTS.newton_not_converged,
        newton_iterations=int(its.max()), residual=float(res.max()), first_failure=first, g=g)


IN_PLANE_WHEEL_DOFS = ("wheel:y", "wheel:z", "wheel:rx")


def wheel_plane_modes(article, n_modes: int = 3, n_candidates: int = 24) -> list[int]:
    """The lowest ``n_modes`` FE modes whose wheel-junction motion lies in the gear's plane (y-z).

    The leg is planar (y-z plane): its modes either move the wheel junction in
    the plane (wheel:y, wheel:z, wheel:rx) or out of it (wheel:x, wheel:ry,
    wheel:rz).  The drop loads the wheel vertically and laterally, i.e. in the
    plane, and the wheel's in-plane motion has three components, so three
    in-plane modes (FE modes 1, 4, 7 of the stand-in) make phi at those DOFs
    square and invertible: q = phi^-1 y is then unique and the static data
    fill the modal space.  (The first four FE modes hold only two in-plane
    ones: 1 and 4.)
    """
    n = min(int(n_candidates), int(article.n_free))
    _, shapes = article.modes(n)
    shapes = np.asarray(shapes)
    inside = np.abs(article.observation_matrix(IN_PLANE_WHEEL_DOFS) @ shapes)
    outside = np.abs(article.observation_matrix(("wheel:x", "wheel:ry", "wheel:rz")) @ shapes)
    picked = [k for k in range(n) if inside[:, k].max() > 1e3 * outside[:, k].max()][:n_modes]
    if len(picked) < n_modes:
        raise ValueError(f"only {len(picked)} in-plane wheel modes among the first {n} FE modes; asked for {n_modes}")
    return picked


def drop_range_static_loads(max_vertical_n: float = 6000.0, lateral_ratio: float = 0.8,
                            max_moment_nm: float = 50.0, n_amplitudes: int = 5, n_ratios: int = 7,
                            max_downward_n: float = 1000.0) -> np.ndarray:
    """Load cases (n, 3) [F_y N, F_z N, M_x N m] at the wheel junction of the drop-range static test.

    Ramps (n_amplitudes steps each, from small to full) along combined
    directions: upward F_z with lateral F_y / F_z in [-lateral_ratio,
    +lateral_ratio] (the drop's scrub force is friction-limited, |F_lat| <=
    0.8 F_n, inward while the gear compresses, outward on the rebound); the same
    with a wheel moment +-max_moment_nm (a third in-plane load direction, so the
    three in-plane modal coordinates are all excited independently and the
    fitted polynomial is determined around the drop's load path, not only on
    it); and small downward loads (the gear extends after lift-off).

    Why the moment: forces alone put the data on a 2-D surface in the 3-D modal
    space; the fit is then exact on it (modal-force residual 2e-4) but the
    stiffness across it is undetermined and the ROM folds (measured: static
    drop-path errors 80 %, case A diverges).  50 N m (about 0.01 rad) pins it;
    larger moments widen the domain the cubic must cover (100 N m: path errors
    1.3 %, 400 N m: 5 %).
    """
    frac = np.arange(1, n_amplitudes + 1) / n_amplitudes
    dirs = [(r, 1.0, 0.0) for r in np.linspace(-lateral_ratio, lateral_ratio, n_ratios)]
    dirs += [(r, 1.0, m) for r in (-lateral_ratio, 0.0, lateral_ratio) for m in (-1.0, 1.0)]
    up = [np.array([r * max_vertical_n, max_vertical_n, m * max_moment_nm]) * f for r, _, m in dirs for f in frac]
    down = [np.array([r * max_downward_n, -max_downward_n, 0.0]) * f for r in (-0.5, 0.0, 0.5) for f in frac]
    return np.array(up + down)


def fit_drop_range_rom(article, modes=None, zeta: float = 0.02, max_vertical_n: float = 6000.0,
                       lateral_ratio: float = 0.8, max_moment_nm: float = 50.0, n_amplitudes: int = 5,
                       moment_weight: float = 1.0):
    """Nonlinear ROM of the article by the papers' direct estimator (seed 000 eqs. 13-15) on a static
    test over the DROP load range (:func:`drop_range_static_loads`).

    Modes: ``modes`` (FE indices) or the three in-plane wheel modes (:func:`wheel_plane_modes`); the
    measured DOFs are the wheel's in-plane y, z, rx, so q = phi^-1 y is exact (a square system), then
    gamma(q) = phi^T F - omega^2 q is solved for all quadratic and cubic coefficients by least squares
    (columns scaled to unit size).  The model carries the six wheel DOFs (zero rows out of the plane)
    and records the static test's range in ``meta["validity"]``.  Synthetic stand-in (virtual static test).

    Measured on the stand-in gear (2026-12-14): quasi-static wheel y/z along the full-order drop load
    paths of cases A-C within 0.9 %; drop peaks (acceleration, tire force) within 0.5 % of the
    full-order FE drop.  The first four FE modes (two in plane) reach only 7-10 %: two in-plane modes
    cannot follow the wheel's three in-plane motions, so q = phi^+ y mixes them.  ``n_amplitudes`` = 5
    matches the static-identification stage's ramps, so the compiled FE static solve is reused.
    """
    from . import _polynomial as poly
    from ._model import ModalROM
    from ._validity import validity_range

    modes = wheel_plane_modes(article, 3) if modes is None else [int(m) for m in modes]
    omega_all, shapes = article.modes(max(modes) + 1)
    omega = np.asarray(omega_all)[modes]
    phi_all = np.asarray(article.observation_matrix(ROM_DOFS)) @ np.asarray(shapes)[:, modes]
    loads = drop_range_static_loads(max_vertical_n, lateral_ratio, max_moment_nm, n_amplitudes)
    y = {d: [] for d in IN_PLANE_WHEEL_DOFS}
    for k in range(0, loads.shape[0], n_amplitudes):  # one ramp per call (one compiled shape)
        ramp = loads[k:k + n_amplitudes]
        out = article.static_test({"wheel:y": ramp[:, 0], "wheel:z": ramp[:, 1], "wheel:rx": ramp[:, 2]})
        for d in IN_PLANE_WHEEL_DOFS:
            y[d].append(out[d])
    disp = np.stack([np.concatenate(y[d]) for d in IN_PLANE_WHEEL_DOFS], axis=1)
    rows = [ROM_DOFS.index(d) for d in IN_PLANE_WHEEL_DOFS]
    phi_m = phi_all[rows]
    if np.linalg.cond(phi_m) > 1e8:
        raise ValueError(
            f"modes {modes} do not separate the wheel's in-plane motion (cond {np.linalg.cond(phi_m):.3g})"
        )
    q = disp @ np.linalg.pinv(phi_m).T
    target = loads @ phi_m - q * omega**2  # the loads act along the measured in-plane DOFs
    basis = np.concatenate([np.asarray(poly.monomials(jnp.asarray(q), 2)),
                            np.asarray(poly.monomials(jnp.asarray(q), 3))], axis=1)
    col = np.max(np.abs(basis), axis=0)
    col = np.where(col > 0, col, 1.0)
    # the moment cases only pin the polynomial off the drop's load path: optionally down-weighted
    w = np.where(loads[:, 2] != 0, moment_weight, 1.0)[:, None]
    coef, *_ = np.linalg.lstsq(w * basis / col, w * target, rcond=1e-12)
    coef = coef / col[:, None]
    nq = poly.n_quadratic(len(modes))
    fit = np.abs(basis @ coef - target).max(0) / np.maximum(np.abs(target).max(0), 1e-30)
    model = ModalROM(omega, np.full(len(modes), zeta), phi_all, ROM_DOFS, coef[:nq].T, coef[nq:].T,
                     meta={"source": "virtual article (synthetic stand-in)",
                           "kind": "direct static fit (seed eqs. 13-15) over the drop load range",
                           "fe_modes": [int(m) for m in modes],
                           "static_test": {"max_vertical_n": float(max_vertical_n),
                                           "lateral_ratio": float(lateral_ratio),
                                           "max_moment_nm": float(max_moment_nm), "n_cases": int(loads.shape[0]),
                                           "measured": list(IN_PLANE_WHEEL_DOFS)},
                           "modal_force_fit_relative_residual": fit.tolist()})
    forces = np.zeros((loads.shape[0], len(ROM_DOFS)))
    forces[:, rows] = loads
    return model.with_meta(validity=validity_range(model, q=q, forces=forces,
                                                   label="drop-range virtual static test (synthetic stand-in)"))


def rom_model_from(lin, a, b):
    from ._model import ModalROM

    return ModalROM(lin.omega, lin.zeta, lin.phi, lin.dofs, a, b,
                    meta={"source": "virtual article (synthetic stand-in)",
                          "kind": "direct static fit (seed eqs. 13-15) over the drop load range"})


def article_drop_rom(article, n_modes: int = 4, zeta: float = 0.02, nonlinear: bool = True, use_step: bool = False):
    """A gear ROM of the article at the wheel DOFs, with participation factors.

    Default: the drop-range direct static fit on the three in-plane wheel modes
    (:func:`fit_drop_range_rom`; ``n_modes`` is then not used).  ``use_step``:
    the STEP ROM of the first ``n_modes`` modes instead (measured: 12-25 % off the
    full-order drop peaks -- its mass-projected coordinates with a linear output
    miss the wheel motion of the relaxed DOFs).  ``nonlinear=False``: the
    linear ROM of the first ``n_modes`` modes.
    """
    rom_model = None
    if nonlinear and use_step and hasattr(article, "step_rom"):
        try:
            rom_model = article.step_rom(n_modes, ROM_DOFS, zeta)
        except Exception as exc:  # noqa: BLE001 -- STEP unavailable or failing: linear modes, said so
            import warnings

            warnings.warn(f"STEP ROM of the article failed ({type(exc).__name__}: {str(exc)[:120]}); "
                          f"using its linear modes", RuntimeWarning, stacklevel=2)
            rom_model = None
    if rom_model is None and nonlinear:
        try:
            rom_model = fit_drop_range_rom(article, zeta=zeta)
        except Exception as exc:  # noqa: BLE001
            import warnings

            warnings.warn(f"drop-range static fit failed ({type(exc).__name__}: {exc}); linear modes",
                          RuntimeWarning, stacklevel=2)
    if rom_model is None:
        rom_model = article.modal_rom(n_modes, ROM_DOFS, zeta)
    return rom_model.with_meta(**participation_from_article(article, rom_model))


def compare_with_full_order(article=None, model=None, cases=None, tire: Optional[Tire] = None, *,
                            quick: bool = True, zeta: float = 0.02, settings: Optional[DropSettings] = None) -> dict:
    """ROM vs full-order peaks for the paper's cases: {case: {..._rom, ..._full, ..._error_pct}}.

    ``model`` defaults to :func:`article_drop_rom` (three in-plane modes); a model without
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
    # a mapping of cases: full_order_drop returns name -> DropResult
    fulls = cast(dict[str, DropResult], full_order_drop(article, dict(cases), tire, zeta=zeta, settings=settings))
    for name, case in cases.items():
        full = fulls[name]
        r = roms[name]
        rec: dict[str, Any] = {"rom": r, "full": full}
        for key, label in (("acceleration", "peak_acceleration"), ("tire_force", "peak_tire_force"),
                           ("deflection", "max_deflection")):
            a, b = float(r.peaks[key]), float(full.peaks[key])
            rec[f"{label}_rom"] = a
            rec[f"{label}_full"] = b
            rec[f"{label}_error_pct"] = 100.0 * abs(a - b) / max(abs(b), 1e-12)
        rec["full_order_succeeded"] = bool(full.succeeded)
        out[name] = rec
    return out
