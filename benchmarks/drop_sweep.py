"""Benchmark: 4096 drop cases (sampled mass, height, attitude, tire and ROM parameters), 0.5 s each.

Ours: ``rom.drop_peak_outputs`` on the whole batch (batch-native: the cases on the arrays' last
axis; transition-matrix ROM step + trapezoidal mass, coupled Newton), split over the host devices
(``integrators.sharded_vmap(..., batched=True, chunk=128)``).  Peer: scipy ``solve_ivp`` looping
over the cases on the same equations (first-order form, constant mass matrix inverted once per
case).  Same accuracy: every method runs at the cheapest setting of its ladder (our step dt,
scipy's rtol) whose max relative error of the peak tire force on a few cases is at most
``--target`` (default 1e-4, as in benchmarks/integrator.py), against a reference (scipy DOP853 at
rtol 1e-11; our scheme at dt = 1e-5 agrees with it to about 1e-8).  scipy is timed on a subset and
scaled to all cases (its per-case cost does not depend on the batch).

Synthetic stand-in gear ROM (``rom.synthetic_gear_rom``).  Writes benchmarks/results/drop_sweep.json.

    python benchmarks/drop_sweep.py [--quick] [--cases 4096] [--scipy-cases 8] [--target 1e-4] [--method RK45]

``--quick``: 512 cases, 3 timed with scipy, 2 for the accuracy ladders (results/drop_sweep_quick.json,
with the full run's ratio beside it).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

import integrators as itg
import rom
from rom import _polynomial as poly
from rom._files import atomic_write_text

rom.configure()  # float64, one CPU device per core (before the first computation)


def sample(n, seed=0):
    """Rig leaves and cases with a leading axis n (uniform scatter around the paper's values)."""
    rng = np.random.default_rng(seed)
    base = rom.default_drop_params()
    u = lambda lo, hi: jnp.asarray(rng.uniform(lo, hi, n))  # noqa: E731
    rigs = jax.tree.map(lambda x: jnp.broadcast_to(x, (n,) + jnp.shape(x)), base)
    rigs = eqx_set(rigs, omega=base.omega[None] * u(0.95, 1.05)[:, None],
                   cubic=base.cubic[None] * u(0.5, 1.5)[:, None, None],
                   vertical_stiffness=75000.0 * u(0.8, 1.2), vertical_damping=175.0 * u(0.7, 1.3))
    cases = rom.DropCase(np.asarray(u(100, 150)), np.asarray(u(0.1, 0.5)), np.asarray(u(-12, 12)))
    return rigs, cases


def eqx_set(rigs, omega, cubic, vertical_stiffness, vertical_damping):
    import equinox as eqx

    return eqx.tree_at(lambda r: (r.omega, r.cubic, r.tire.vertical_stiffness, r.tire.vertical_damping), rigs,
                       (omega, cubic, vertical_stiffness, vertical_damping))


def take(tree, i):
    return jax.tree.map(lambda x: np.asarray(x[i]), tree)


# ----------------------------------------------------------------------------- scipy peer
def scipy_case(rig, case, duration, rtol, method, t_eval, g=9.80665):
    from scipy.integrate import solve_ivp

    l = rig.omega.shape[0]
    tire = rig.tire
    th = np.deg2rad(float(case.attitude_deg))
    px, py, pz = np.asarray(rig.wheel_shapes)
    w_z, w_x, w_y = np.cos(th) * pz + np.sin(th) * px, np.cos(th) * px - np.sin(th) * pz, py
    gam_z = np.cos(th) * np.asarray(rig.participation[2]) + np.sin(th) * np.asarray(rig.participation[0])
    m_w = float(tire.mass)
    ws, rs = np.asarray(rig.wheel_shapes), np.asarray(rig.rotation_shapes)
    a_mat = np.eye(l) + m_w * ws.T @ ws + (rs.T * np.array([tire.inertia_xx, tire.inertia_xx, tire.inertia_zz])) @ rs
    cpl = gam_z + m_w * w_z
    # the modelled leg carries mass_share of the case's mass (Table 4's cases: half, two wheels); lift and
    # forward speed are not in these equations
    if float(np.max(np.abs(case.lift_factor))) > 0 or float(np.max(np.abs(case.forward_speed))) > 0:
        raise ValueError("scipy_case: the peer models a vertical drop without lift (lift_factor = 0, forward_speed = 0)")
    m_tot = float(case.mass) * float(case.mass_share) + float(rig.gear_mass) + m_w
    big = np.block([[np.array([[m_tot]]), cpl[None]], [cpl[:, None], a_mat]])
    inv = np.linalg.inv(big)
    omega, zeta = np.asarray(rig.omega), np.asarray(rig.zeta)
    c_m, k_m = 2 * zeta * omega, omega**2
    b = np.asarray(rig.cubic)
    a2 = None if rig.quadratic is None else np.asarray(rig.quadratic)
    i3 = poly.monomial_indices(l, 3)
    i2 = poly.monomial_indices(l, 2)
    K, C = float(tire.vertical_stiffness), float(tire.vertical_damping)
    clat, mu, vref = float(tire.lateral_stiffness_per_deg), float(tire.friction), float(tire.slip_velocity_ref)

    def tire_forces(z, zd, q, v):
        tau = -(z + w_z @ q)
        taud = -(zd + w_z @ v)
        fn = np.where(tau > 0, np.maximum(K * np.maximum(tau, 0) + C * taud, 0.0), 0.0)
        alpha = np.degrees(np.arctan((w_y @ v) / np.sqrt((w_x @ v) ** 2 + vref**2)))
        lim = mu * fn
        fl = -np.where(lim > 0, lim * np.tanh(clat * alpha / np.where(lim > 0, lim, 1.0)), 0.0)
        return fn, fl

    def rhs(t, s):
        z, zd, q, v = s[0], s[1], s[2:2 + l], s[2 + l:]
        fn, fl = tire_forces(z, zd, q, v)
        gam = b @ np.prod(q[i3], axis=1)
        if a2 is not None:
            gam = gam + a2 @ np.prod(q[i2], axis=1)
        f = np.empty(1 + l)
        f[0] = -m_tot * g + fn
        f[1:] = -cpl * g - gam - c_m * v - k_m * q + w_z * fn + w_y * fl
        acc = inv @ f
        return np.concatenate([[zd, acc[0]], v, acc[1:]])

    s0 = np.zeros(2 + 2 * l)
    s0[1] = -np.sqrt(2 * g * float(case.height))
    sol = solve_ivp(rhs, (0.0, duration), s0, method=method, rtol=rtol, atol=rtol * 1e-3, t_eval=t_eval)
    z, zd, q, v = sol.y[0], sol.y[1], sol.y[2:2 + l], sol.y[2 + l:]
    fn, _ = tire_forces(z, zd, q, v)
    return float(np.max(fn)), sol.nfev


# ----------------------------------------------------------------------------- main
DT_LADDER = (2e-3, 1.6e-3, 1.25e-3, 1e-3, 8e-4, 6.4e-4, 5e-4, 4e-4, 3.2e-4, 2.5e-4, 2e-4, 1.6e-4, 1.25e-4, 1e-4)
RTOL_LADDER = (1e-2, 3e-3, 1e-3, 3e-4, 1e-4, 1e-5, 1e-6, 1e-7, 1e-8, 1e-9)
CHUNK = 128


def ours_runner(settings):
    return itg.sharded_vmap(lambda b, _: rom.drop_peak_outputs(b[0], b[1], settings), batched=True, chunk=CHUNK)


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--cases", type=int, default=4096)
    p.add_argument("--scipy-cases", type=int, default=8, help="cases timed with scipy (scaled to --cases)")
    p.add_argument("--accuracy-cases", type=int, default=4)
    p.add_argument("--target", type=float, default=1e-4, help="max relative peak-force error for every method")
    p.add_argument("--duration", type=float, default=0.5)
    p.add_argument("--rtol", type=float, default=1e-9, help="our Newton tolerance (accuracy is measured anyway)")
    p.add_argument("--method", default="RK45", help="scipy solve_ivp method (RK45, DOP853, LSODA, Radau)")
    p.add_argument("--out", default=None, help="result file (default results/drop_sweep.json, _quick.json with --quick)")
    p.add_argument("--quick", action="store_true", help="512 cases, 3 scipy cases, 2 accuracy cases")
    args = p.parse_args(argv)
    if args.quick:
        args.cases, args.scipy_cases, args.accuracy_cases = 512, 3, 2
    results = Path(__file__).parent / "results"
    args.out = args.out or str(results / ("drop_sweep_quick.json" if args.quick else "drop_sweep.json"))

    rigs, cases = sample(args.cases)
    n_acc = args.accuracy_cases
    sub = lambda tree, n: jax.tree.map(lambda x: x[:n], tree)  # noqa: E731
    t_ref = np.arange(0.0, args.duration, 1e-5)
    ref = np.array([scipy_case(take(rigs, i), take(cases, i), args.duration, 1e-11, "DOP853", t_ref)[0]
                    for i in range(n_acc)])

    # Our step: the largest dt of the ladder that reaches the target.
    ours_ladder, dt = [], None
    for dt_try in DT_LADDER:
        s_try = rom.DropSettings(duration=args.duration, dt=dt_try, save_every=1, rtol=args.rtol)
        peak = np.asarray(jax.jit(lambda r, c: rom.drop_peak_outputs(r, c, s_try))(
            sub(rigs, n_acc), sub(cases, n_acc))["peak_tire_force_n"])
        err = float(np.max(np.abs(peak - ref) / ref))
        ours_ladder.append({"dt": dt_try, "max_rel_error": err})
        if err <= args.target:
            dt, ours_err = dt_try, err
            break
    if dt is None:
        dt, ours_err = DT_LADDER[-1], ours_ladder[-1]["max_rel_error"]
    settings = rom.DropSettings(duration=args.duration, dt=dt, save_every=1, rtol=args.rtol)
    run = ours_runner(settings)
    t0 = time.perf_counter()
    jax.block_until_ready(run((rigs, cases)))  # compile (and a first run)
    t_first = time.perf_counter() - t0
    t0 = time.perf_counter()
    out = jax.block_until_ready(run((rigs, cases)))
    t_ours = time.perf_counter() - t0
    failed = int(np.sum(np.asarray(out["failed"])))

    # scipy: the loosest tolerance of the ladder that reaches the target.
    t_eval = np.arange(0.0, args.duration, dt / 8)
    chosen = None
    ladder = []
    for rtol in RTOL_LADDER:
        errs = []
        for i in range(n_acc):
            peak, _ = scipy_case(take(rigs, i), take(cases, i), args.duration, rtol, args.method, t_eval)
            errs.append(abs(peak - ref[i]) / ref[i])
        ladder.append({"rtol": rtol, "max_rel_error": float(max(errs))})
        if max(errs) <= args.target:
            chosen = rtol
            break
    if chosen is None:
        chosen = ladder[-1]["rtol"]
    n_sc = min(args.scipy_cases, args.cases)
    t0 = time.perf_counter()
    nfev = 0
    for i in range(n_sc):
        _, nf = scipy_case(take(rigs, i), take(cases, i), args.duration, chosen, args.method, t_eval)
        nfev += nf
    t_scipy_per_case = (time.perf_counter() - t0) / n_sc
    t_scipy = t_scipy_per_case * args.cases
    ratio = t_scipy / t_ours
    steps = int(round(args.duration / dt))

    result = {
        "benchmark": "drop_sweep",
        "note": "synthetic stand-in gear ROM; scipy timed on a subset and scaled per case",
        "cases": args.cases,
        "duration_s": args.duration,
        "target_max_rel_error": args.target,
        "reference": "scipy DOP853 rtol 1e-11 (peak over a 10 us grid)",
        "newton_rtol": args.rtol,
        "ours": {"dt_s": dt, "steps": steps, "ladder": ours_ladder, "seconds": t_ours,
                 "compile_and_first_run_seconds": t_first, "cases_per_s": args.cases / t_ours,
                 "case_steps_per_s": args.cases * steps / t_ours, "devices": len(jax.local_devices()),
                 "chunk": CHUNK, "failed_cases": failed, "peak_force_max_rel_error": ours_err},
        "scipy": {"method": args.method, "rtol": chosen, "ladder": ladder, "timed_cases": n_sc,
                  "seconds_per_case": t_scipy_per_case, "seconds_all_cases_est": t_scipy,
                  "cases_per_s": 1.0 / t_scipy_per_case, "mean_rhs_evaluations": nfev / n_sc},
        "ratios": {"scipy": ratio},
        "machine": {"platform": platform.platform(), "cpu_count": os.cpu_count(),
                    "jax_backend": jax.default_backend(), "devices": [str(d) for d in jax.devices()],
                    "load_average": os.getloadavg() if hasattr(os, "getloadavg") else None},
    }
    print(f"{'':10s} {'cases/s':>12s} {'s (all cases)':>14s} {'peak-force err':>15s}  setting")
    print(f"{'ours':10s} {args.cases / t_ours:12.1f} {t_ours:14.2f} {ours_err:15.2e}  dt {dt:g} s ({steps} steps)")
    print(f"{'scipy':10s} {1 / t_scipy_per_case:12.2f} {t_scipy:14.1f} "
          f"{[x for x in ladder if x['rtol'] == chosen][0]['max_rel_error']:15.2e}  {args.method}, rtol {chosen:g}")
    print(f"ratio scipy/ours: {ratio:.1f}x  (failed cases: {failed})")
    if args.quick:
        from _common import quick_vs_full

        result["quick"] = True
        result["relation_to_full_run"] = quick_vs_full(
            "drop_sweep", result["ratios"], "512 cases (full: 4096), 3 scipy cases, 2 accuracy cases; our cost per "
            "case falls with the batch, scipy's does not, so the quick ratio is a lower bound of the full run's")
    path = Path(args.out)
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(path, json.dumps(result, indent=2) + "\n", overwrite=True)
    print(f"wrote {path}")
    return result


if __name__ == "__main__":
    main()
