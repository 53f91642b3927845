"""Does optax serve the output-error fits?  Levenberg-Marquardt against optax on one long-recording fit.

Synthetic stand-in: a 2-mode linear ROM driven by a broadband force for N
samples; the "measurement" is its displacement at two DOFs plus 1 % noise.
Fitted: log omega and log zeta of both modes (4 parameters) from a start 1 %
off in frequency and 1.5x in damping.  (A cubic term fitted alongside sent
LM and L-BFGS alike to a local minimum from this start, so it is left out:
the comparison is of the optimisers, not of the identifiability.)  Each method minimises the same sum of squared output errors
(one simulation per residual):

* the project's Levenberg-Marquardt (``identification._least_squares``; one
  forward-mode Jacobian per step, 4 tangents);
* ``optax.adam`` at three learning rates (one reverse pass per step);
* ``optax.lbfgs`` with its zoom line search.

Reported: final cost relative to the noise floor, steps, simulations and wall
time.  Needs optax (not a project dependency: ``pip install optax``).

    python benchmarks/optax_output_error.py [--quick] [--samples N] [--steps N]

``ratios``: each optax method's wall time over LM's (its final cost beside it: a ratio only compares
like with like where both reach the noise floor).  ``--quick``: 2000 samples, 150 optax steps
(results/optax_output_error_quick.json, with the full run's ratios beside it).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import optax

import rom
from identification._least_squares import levenberg_marquardt

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import machine, quick_vs_full, write_results  # noqa: E402

DT = 2e-3


def setup(n_samples, seed=0):
    rng = np.random.default_rng(seed)
    omega = 2 * np.pi * np.array([5.0, 13.0])
    zeta = np.array([0.02, 0.03])
    phi = np.array([[1.0, 0.6], [0.7, -0.9]])
    force = np.zeros((n_samples, 2))
    force[:, 0] = 40.0 * np.convolve(rng.normal(size=n_samples), np.ones(5) / 5, mode="same")

    def model(theta):
        return rom.ModalROM(jnp.exp(theta[:2]), jnp.exp(theta[2:4]), phi, ["a:z", "b:z"])

    def simulate(theta):
        return rom.simulate(model(theta), force, DT, throw=False, checkpoint=False).y

    truth = jnp.concatenate([jnp.log(omega), jnp.log(zeta)])
    y_true = np.asarray(simulate(truth))
    sigma = 0.01 * y_true.std(axis=0)
    y = y_true + sigma * rng.normal(size=y_true.shape)

    def residual(theta, args=None):
        return ((simulate(theta) - y) / sigma).reshape(-1)

    theta0 = jnp.concatenate([jnp.log(omega * 1.01), jnp.log(1.5 * zeta)])
    return residual, theta0, truth, y.size


def timed(f):
    t0 = time.perf_counter()
    out = jax.block_until_ready(f())
    return out, time.perf_counter() - t0


def run_lm(residual, theta0):
    fit = jax.jit(lambda th: levenberg_marquardt(residual, th, None, max_steps=40))
    timed(lambda: fit(theta0))  # compile
    res, sec = timed(lambda: fit(theta0))
    steps = int(res.steps)
    return {
        "cost": float(res.cost),
        "steps": steps,
        "simulations": "~%d (1 Jacobian pass of 4 tangents + 1 trial per step)" % steps,
        "seconds": sec,
        "converged": bool(res.converged),
        "theta": np.asarray(res.theta).tolist(),
    }


def run_optax(residual, theta0, opt, n_steps, name):
    loss = lambda th: jnp.sum(residual(th) ** 2)  # noqa: E731
    vg = optax.value_and_grad_from_state(loss) if name == "lbfgs" else jax.value_and_grad(loss)

    @jax.jit
    def step(carry, _):
        th, st = carry
        if name == "lbfgs":
            value, g = vg(th, state=st)
            upd, st = opt.update(g, st, th, value=value, grad=g, value_fn=loss)
        else:
            value, g = vg(th)
            upd, st = opt.update(g, st, th)
        return (optax.apply_updates(th, upd), st), value

    @jax.jit
    def fit(th):
        (th, _), values = jax.lax.scan(step, (th, opt.init(th)), None, length=n_steps)
        return th, values

    timed(lambda: fit(theta0))
    (th, values), sec = timed(lambda: fit(theta0))
    cost = float(loss(th))
    return {"cost": cost, "steps": n_steps, "seconds": sec, "theta": np.asarray(th).tolist(),
            "cost_at_step": {str(k): float(values[k - 1]) for k in (10, 50, 100, 200, n_steps) if k <= n_steps}}


def main(argv=None):
    rom.configure()  # float64 and one CPU device per core (importing changes no setting)
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=5000)
    ap.add_argument("--steps", type=int, default=300)
    ap.add_argument("--quick", action="store_true", help="2000 samples, 150 optax steps")
    a = ap.parse_args(argv)
    if a.quick:
        a.samples, a.steps = 2000, 150
    residual, theta0, truth, n_res = setup(a.samples)
    floor = float(n_res)  # E[sum r^2] at the truth with unit-variance noise
    out = {"samples": a.samples, "residuals": n_res, "noise_floor_cost": floor, "truth": np.asarray(truth).tolist(),
           "start_cost": float(jnp.sum(residual(theta0) ** 2)), "truth_cost": float(jnp.sum(residual(truth) ** 2))}
    out["lm"] = run_lm(residual, theta0)
    for lr in (1e-3, 1e-2, 1e-1):
        out[f"adam_lr{lr:g}"] = run_optax(residual, theta0, optax.adam(lr), a.steps, "adam")
    out["lbfgs"] = run_optax(residual, theta0, optax.lbfgs(), min(a.steps, 100), "lbfgs")
    print(f"start cost/floor {out['start_cost'] / floor:.4g}, truth cost/floor {out['truth_cost'] / floor:.4g}")
    methods = {k: v for k, v in out.items() if isinstance(v, dict)}
    for k, v in methods.items():
        print(f"{k:12s} cost/floor {v['cost'] / floor:10.4g}  steps {v['steps']:4d}  {v['seconds']:7.2f} s")
    lm_s = out["lm"]["seconds"]
    out["ratios"] = {f"optax_{k}": v["seconds"] / lm_s for k, v in methods.items() if k != "lm"}
    out["cost_over_floor"] = {k: v["cost"] / floor for k, v in methods.items()}
    out["note"] = ("synthetic stand-in recording; ratios are the optax method's wall time / LM's, each at its own "
                   "final cost (cost_over_floor): optax runs a fixed step count")
    out["machine"] = machine()
    if a.quick:
        out["quick"] = True
        out["relation_to_full_run"] = quick_vs_full(
            "optax_output_error", out["ratios"], "2000 samples, 150 optax steps (full: 5000, 300)")
    print(f"wrote {write_results('optax_output_error', out, quick=a.quick)}")


if __name__ == "__main__":
    main()
