"""Which parameters matter: gradients of statistics, local derivatives, Sobol indices, tornado.

* :func:`statistic_gradient` -- d mean / d theta and d std / d theta of an output,
  theta being the distribution parameters (means, stds, covariances: the
  reparameterisation trick, x = g(u; theta) with u fixed) *and* the float
  leaves of the base parameters (e.g. every ROM coefficient that is not
  sampled).  Streams over chunks like the sweep (one reverse pass per case):
  mean = S1/S0, d mean = G1/S0, var = S2/S0 - mean^2,
  d var = 2 (G2/S0 - mean d mean), with S_k = sum f^k, G1 = sum grad f,
  G2 = sum f grad f over the cases that did not fail.
* :func:`local_sensitivities` -- d y / d x_i at the medians of the inputs, also
  scaled by the input standard deviation ("sigma-normalised") and as an
  elasticity (x / y) d y / d x.
* :func:`sobol_indices` -- first-order (Saltelli 2010) and total (Jansen 1999)
  variance-based indices of each distribution key (a key is one group: all its
  columns are resampled together), from a scrambled Sobol A/B design of
  n (k + 2) cases, with percentile-bootstrap confidence intervals (``scipy.stats.bootstrap``).
* :func:`tornado` -- one-at-a-time swings: each group at its low/high quantile
  (default 5 % / 95 %), the others at their medians.
"""

from __future__ import annotations

import time
import warnings
from typing import Optional

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from scipy import stats as _st

import integrators as itg

from ._distributions import ParameterSpace, UnitSampler
from ._runner import CaseEvaluator, _bar, batched_scenario, case_parameters


def _output_fn(scenario_fn, output):
    def f(params):
        out = scenario_fn(params)
        if output not in out:
            raise ValueError(
                f"output {output!r} is not produced by the scenario; it gives {sorted(k for k in out if k != 'failed')}"
            )
        return out[output], jnp.asarray(out.get("failed", False), bool).reshape(())

    return f


class GradientSums(eqx.Module):
    """Per-chunk sums of a statistic gradient (see :func:`gradient_chunk_sums`).

    ``chunks[j]`` is the global chunk index of row j of ``sums``; a row is
    ``[S0, S1, S2, G1 (flattened), G2 (flattened)]`` with S_k = sum f^k, G1 = sum grad f and
    G2 = sum f grad f over the chunk's cases that did not fail.  ``template`` has the structure
    (and shapes) of the gradient pair ``(distributions, base)`` that G1/G2 unflatten to.
    """

    output: str = eqx.field(static=True)
    n: int = eqx.field(static=True)
    chunk_size: int = eqx.field(static=True)
    chunks: np.ndarray
    sums: np.ndarray
    template: tuple
    chunk_seconds: list

    @property
    def n_chunks(self) -> int:
        return -(-self.n // self.chunk_size)

    @property
    def width(self) -> int:
        return 3 + 2 * sum(int(np.size(x)) for x in jax.tree.leaves(self.template))


def _flatten_sums(c0, c1, c2, g1, g2) -> np.ndarray:
    leaves = [np.ravel(np.asarray(x, np.float64)) for x in jax.tree.leaves((g1, g2))]
    return np.concatenate([np.asarray([c0, c1, c2], np.float64), *leaves])


def _unflatten(template, vec):
    leaves, treedef = jax.tree.flatten(template)
    out, at = [], 0
    for leaf in leaves:
        size = int(np.size(leaf))
        out.append(vec[at:at + size].reshape(np.shape(leaf)))
        at += size
    return jax.tree.unflatten(treedef, out)


def gradient_chunk_sums(scenario_fn, base, distributions: dict, n: int, output: str, chunk_size: int = 4096,
                        sampler: str = "random", seed: int = 0, devices=None, progress: bool = False,
                        chunks=None) -> GradientSums:
    """The per-chunk sums behind :func:`statistic_gradient`, for the chunks listed in ``chunks``
    (global indices; default all).  A process of a multi-host job computes its own chunks and the
    sums of all processes are combined in chunk order (:func:`rom.sweep.distributed_statistic_gradient`).
    """
    if not isinstance(n, (int, np.integer)) or n < 1:
        raise ValueError(f"n must be a positive integer number of cases, got {n!r}")
    space = ParameterSpace(base, distributions)
    dyn_base, static_base = eqx.partition(space.base, eqx.is_inexact_array)
    dyn_dist, static_dist = eqx.partition(space.distributions, eqx.is_inexact_array)

    run_batch = batched_scenario(scenario_fn)

    def to_params(dd, db, u):
        return case_parameters(space, u, eqx.combine(dd, static_dist), eqx.combine(db, static_base))[0]

    def cases(u, shared):
        # One reverse pass for the whole batch, taken w.r.t. each case's own parameters (a batched
        # pytree): every case's gradient stays separate, so a failed case or a non-finite
        # gradient is dropped without touching the others.
        def values(params):
            out = run_batch(params)
            if output not in out:
                raise ValueError(f"output {output!r} is not produced by the scenario; it gives "
                                 f"{sorted(k for k in out if k != 'failed')}")
            failed = jnp.broadcast_to(jnp.asarray(out.get("failed", False), bool), (u.shape[0],))
            return out[output], failed

        params = to_params(*shared, u=u)
        dyn_params, static_params = eqx.partition(params, eqx.is_inexact_array)
        val, pull, failed = jax.vjp(lambda dp: values(eqx.combine(dp, static_params)), dyn_params, has_aux=True)
        (g_case,) = pull(jnp.ones_like(val))
        bad = failed | ~jnp.isfinite(val)
        for g in jax.tree.leaves(g_case):
            bad = bad | ~jnp.all(jnp.isfinite(g.reshape(g.shape[0], -1)), axis=1)
        g_case = jax.tree.map(lambda g: jnp.where(bad.reshape((-1,) + (1,) * (g.ndim - 1)), 0.0, g), g_case)
        return jnp.where(bad, 0.0, val), bad, g_case

    devices = list(jax.local_devices() if devices is None else devices)
    chunk = int(-(-int(chunk_size) // len(devices)) * len(devices))
    n_chunks = -(-int(n) // chunk)
    chunks = list(range(n_chunks)) if chunks is None else [int(i) for i in chunks]
    outside = [i for i in chunks if not 0 <= i < n_chunks]
    if outside:
        raise ValueError(f"chunks {outside[:5]} are outside 0..{n_chunks - 1} ({n} cases in chunks of {chunk})")
    run = itg.sharded_vmap(cases, devices, batched=True, chunk=getattr(scenario_fn, "preferred_chunk", None))

    @jax.jit
    def to_shared(u, weights, g_case, shared):
        # sum_i weights_i (d params_i / d shared)^T g_i: the pull-back of the per-case gradients
        _, pull = jax.vjp(lambda dd, db: eqx.partition(to_params(dd, db, u), eqx.is_inexact_array)[0], *shared)
        return pull(jax.tree.map(lambda g: g * weights.reshape((-1,) + (1,) * (g.ndim - 1)), g_case))

    @jax.jit
    def reduce(val, bad, m):
        ok = (~bad) & (jnp.arange(val.shape[0]) < m)
        w = ok.astype(val.dtype)
        v = val * w
        return jnp.sum(w), jnp.sum(v), jnp.sum(v * v), w, v

    units = UnitSampler(sampler, space.dim, n, seed)
    template = jax.tree.map(np.asarray, (dyn_dist, dyn_base))
    rows = []
    bar = _bar(sum(min(chunk, n - i * chunk) for i in chunks), progress, f"grad {output}")
    chunk_seconds = []
    for i in chunks:
        tc = time.perf_counter()
        a, b = i * chunk, min(n, (i + 1) * chunk)
        u = units.rows(a, b)
        if b - a < chunk:
            u = np.concatenate([u, np.repeat(u[-1:], chunk - (b - a), axis=0)])
        u = jnp.asarray(u)
        val, bad, g_case = run(u, (dyn_dist, dyn_base))
        c0, c1, c2, w, v = reduce(val, bad, b - a)
        g1 = to_shared(u, w, g_case, (dyn_dist, dyn_base))
        g2 = to_shared(u, v, g_case, (dyn_dist, dyn_base))
        rows.append(_flatten_sums(c0, c1, c2, g1, g2))
        chunk_seconds.append(time.perf_counter() - tc)
        bar.update(b - a)
    bar.close()
    width = 3 + 2 * sum(int(np.size(x)) for x in jax.tree.leaves(template))
    return GradientSums(output, int(n), chunk, np.asarray(chunks, np.int64),
                        np.stack(rows) if rows else np.zeros((0, width)), template, chunk_seconds)


def gradient_statistics(parts: GradientSums) -> dict:
    """Mean, std and their gradients from the sums of *every* chunk (added in chunk order, so the
    result does not depend on how the chunks were spread over processes)."""
    order = np.argsort(parts.chunks, kind="stable")
    if not np.array_equal(parts.chunks[order], np.arange(parts.n_chunks)):
        missing = sorted(set(range(parts.n_chunks)) - set(parts.chunks.tolist()))
        raise ValueError(f"gradient sums of chunks {missing[:20]} are missing (or some are repeated)")
    total = parts.sums[order[0]].copy()
    for j in order[1:]:
        total += parts.sums[j]
    s0, s1, s2 = (float(x) for x in total[:3])
    half = (total.size - 3) // 2
    G1, G2 = _unflatten(parts.template, total[3:3 + half]), _unflatten(parts.template, total[3 + half:])
    n, output = parts.n, parts.output
    n_ok = int(round(s0))
    if n_ok < 2:
        raise ValueError(f"fewer than 2 of {n} cases succeeded; no statistics")
    if n_ok < n:
        warnings.warn(
            f"{n - n_ok} of {n} cases failed and are excluded from the gradient", RuntimeWarning, stacklevel=3
        )
    mean = s1 / s0
    var = max(s2 / s0 - mean * mean, 0.0)
    std = var**0.5
    dmean = jax.tree.map(lambda g: np.asarray(g) / s0, G1)
    dvar = jax.tree.map(lambda g2, dm: 2 * (np.asarray(g2) / s0 - mean * dm), G2, dmean)
    dstd = jax.tree.map(lambda dv: dv / (2 * std) if std > 0 else np.zeros_like(dv), dvar)
    return {
        "output": output,
        "mean": mean,
        "grad_mean_named": named_leaves(dmean),
        "grad_std_named": named_leaves(dstd),
        "std": std,
        "grad_mean": {"distributions": dmean[0], "base": dmean[1]},
        "grad_std": {"distributions": dstd[0], "base": dstd[1]},
        "n_ok": n_ok,
        "failed": n - n_ok,
        "chunk_size": parts.chunk_size,
        "chunk_seconds": list(parts.chunk_seconds),  # the first includes compilation
    }


def statistic_gradient(scenario_fn, base, distributions: dict, n: int, output: str, chunk_size: int = 4096,
                       sampler: str = "random", seed: int = 0, devices=None, progress: bool = False) -> dict:
    """Mean and std of ``output`` over ``n`` cases and their gradients (see module docstring).

    Returns ``{"mean", "std", "grad_mean": {"distributions", "base"}, "grad_std": {...}, "n_ok", "failed", "seconds"}``;
    the gradient trees have the structure of ``space.distributions`` (resolved distributions) and of the
    float leaves of ``base`` (others None).  Across the processes of a ``jax.distributed`` job:
    :func:`rom.sweep.distributed_statistic_gradient`.
    """
    t0 = time.perf_counter()
    parts = gradient_chunk_sums(
        scenario_fn, base, distributions, n, output, chunk_size, sampler, seed, devices, progress
    )
    out = gradient_statistics(parts)
    out["seconds"] = time.perf_counter() - t0
    return out


def named_leaves(tree) -> dict:
    """{"distributions.mass.mean[0]": value, "base.gear_stiffness": value, ...} of a gradient pair."""
    out = {}
    for prefix, sub in zip(("distributions", "base"), tree):
        for kp, leaf in jax.tree_util.tree_flatten_with_path(sub)[0]:
            stem = prefix + "".join(
                f".{k.key}" if hasattr(k, "key") else f".{k.name}" if hasattr(k, "name") else f"[{k.idx}]" for k in kp)
            a = np.asarray(leaf)
            if a.ndim == 0:
                out[stem] = float(a)
            else:
                for idx in np.ndindex(*a.shape):
                    out[f"{stem}[{','.join(map(str, idx))}]"] = float(a[idx])
    return out


def local_sensitivities(scenario_fn, base, distributions: dict, output: str) -> dict:
    """d output / d x at the input medians; sigma-normalised and elasticities, sorted by importance."""
    space = ParameterSpace(base, distributions)
    f_out = _output_fn(scenario_fn, output)
    x0 = space.nominal()

    def f(x):
        return f_out(space.insert(space.base, x))[0]

    y0, bad = f_out(space.insert(space.base, x0))
    jac = jax.jacfwd(f)(x0) if space.dim <= 32 else jax.jacrev(f)(x0)
    jac, x0, sd = np.asarray(jac), np.asarray(x0), np.asarray(space.std())
    y0 = float(y0)
    cols = [
        {"parameter": name, "nominal": float(x), "derivative": float(d), "sigma_normalized": float(d * s),
         "elasticity": float(d * x / y0) if y0 != 0 else float("nan")}
        for name, x, d, s in zip(space.column_names, x0, jac, sd)
    ]
    cols.sort(key=lambda c: -abs(c["sigma_normalized"]))
    groups = {k: float(np.sqrt(np.sum((jac[a:b] * sd[a:b]) ** 2))) for k, (a, b) in space.groups.items()}
    return {"output": output, "nominal_output": y0, "failed": bool(bad), "columns": cols, "groups": groups}


def sobol_indices(scenario_fn, base, distributions: dict, n: int, output: str, chunk_size: int = 4096,
                  seed: int = 0, devices=None, progress: bool = False, n_boot: int = 200,
                  confidence: float = 0.95) -> dict:
    """First-order and total Sobol indices per distribution key; n (k + 2) scenario runs."""
    t0 = time.perf_counter()
    space = ParameterSpace(base, distributions)
    d = space.dim
    groups = list(space.groups.items())
    k = len(groups)
    ab = UnitSampler("sobol", 2 * d, n, seed).rows(0, n)
    A, B = ab[:, :d], ab[:, d:]
    blocks = [A, B]
    for _, (a, b) in groups:
        m = A.copy()
        m[:, a:b] = B[:, a:b]
        blocks.append(m)
    ev = CaseEvaluator(scenario_fn, space, [output], min(chunk_size, n * (k + 2)), devices)
    res, bad, _ = ev.evaluate(np.concatenate(blocks), progress, f"sobol {output}")
    f = res[output].reshape(k + 2, n)
    ok = ~bad.reshape(k + 2, n).any(axis=0)
    n_ok = int(ok.sum())
    if n_ok < 10:
        raise ValueError(f"only {n_ok} of {n} Sobol rows succeeded; no indices")
    if n_ok < n:
        warnings.warn(f"{n - n_ok} of {n} Sobol rows had a failed case and are excluded", RuntimeWarning, stacklevel=2)
    f = f[:, ok]

    out = sobol_from_rows(f, [name for name, _ in groups], n_boot, confidence, seed)
    ranked = sorted(out, key=lambda g: -out[g]["total"])
    return {"output": output, "indices": out, "ranking": ranked, "variance": float(np.var(f[:2])), "n": int(n),
            "cases": int(n * (k + 2)), "failed_rows": int(n - n_ok), "seconds": time.perf_counter() - t0,
            "estimators": "first: Saltelli 2010; total: Jansen 1999"}


def _sobol_estimate(fs):
    """First-order and total indices of rows fs (k + 2, ..., n): A, B, AB_1..AB_k.

    The estimators of ``scipy.stats.sobol_indices`` (Saltelli 2010 first order,
    Jansen 1999 total, outputs centred on the mean of A and B); scipy's needs n
    a power of 2 and so cannot take the rows left after failed cases, so the
    formula is here (tests compare the two on a full design).
    """
    # Centering changes no expectation but removes the mean's large contribution to the variance.
    fs = fs - np.mean(fs[:2], axis=(0, -1), keepdims=True)[0]
    fA, fB, fAB = fs[0], fs[1], fs[2:]
    var = np.var(np.concatenate([fA, fB], axis=-1), axis=-1)
    safe = np.where(var > 0, var, 1.0)
    first = np.where(var > 0, np.mean(fB * (fAB - fA), axis=-1) / safe, 0.0)
    total = np.where(var > 0, 0.5 * np.mean((fA - fAB) ** 2, axis=-1) / safe, 0.0)
    return first, total, var


def sobol_from_rows(f, names, n_boot: int = 200, confidence: float = 0.95, seed: int = 0) -> dict:
    """Sobol indices and percentile-bootstrap CIs (``scipy.stats.bootstrap`` over the rows) of evaluations
    ``f`` (k + 2, n) of a pick-freeze design (rows A, B, then AB_j: A with group j's columns from B)."""
    f = np.asarray(f, dtype=float)
    k = len(names)
    if f.ndim != 2 or f.shape[0] != k + 2 or f.shape[1] < 2:
        raise ValueError(f"f must have shape (k + 2, n) = ({k + 2}, n >= 2) for {k} groups, got {f.shape}")
    n = f.shape[1]
    first, total, _ = _sobol_estimate(f)
    boot = _st.bootstrap((np.arange(n),), lambda idx, axis: np.concatenate(_sobol_estimate(f[:, idx])[:2]),
                         n_resamples=n_boot, batch=max(1, min(n_boot, 2_000_000 // (n * (k + 2)))),
                         vectorized=True, confidence_level=confidence, method="percentile",
                         rng=np.random.default_rng(seed))
    low, high = boot.confidence_interval.low, boot.confidence_interval.high
    return {name: {"first": float(first[j]), "first_ci": [float(low[j]), float(high[j])],
                   "total": float(total[j]), "total_ci": [float(low[k + j]), float(high[k + j])]}
            for j, name in enumerate(names)}


def tornado(scenario_fn, base, distributions: dict, output: str, low: float = 0.05, high: float = 0.95,
            devices=None, chunk_size: Optional[int] = None) -> dict:
    """One-at-a-time output swings, each distribution key at its ``low``/``high`` quantile.

    ``chunk_size`` (default: the 2k + 1 rows) equal to an earlier sweep's reuses its compiled batch.
    """
    if not 0 < low < high < 1:
        raise ValueError(f"need 0 < low < high < 1 (quantiles), got low={low}, high={high}")
    space = ParameterSpace(base, distributions)
    groups = list(space.groups.items())
    rows = [np.full(space.dim, 0.5)]
    for _, (a, b) in groups:
        for q in (low, high):
            r = np.full(space.dim, 0.5)
            r[a:b] = q
            rows.append(r)
    ev = CaseEvaluator(scenario_fn, space, [output], chunk_size or len(rows), devices)
    res, bad, _ = ev.evaluate(np.asarray(rows))
    y = res[output]
    bars = []
    for j, (name, _) in enumerate(groups):
        lo_v, hi_v = float(y[1 + 2 * j]), float(y[2 + 2 * j])
        bars.append({"parameter": name, "low": lo_v, "high": hi_v, "swing": abs(hi_v - lo_v),
                     "failed": bool(bad[1 + 2 * j] or bad[2 + 2 * j])})
    bars.sort(key=lambda b: -b["swing"])
    return {"output": output, "nominal": float(y[0]), "quantiles": [low, high], "bars": bars}


def regression_sensitivities(result, output: str, groups: Optional[dict] = None) -> dict:
    """Standardised regression coefficients of ``output`` on the sampled inputs of a finished sweep.

    Free (no extra runs): SRC_i = b_i sd(x_i) / sd(y) of the least-squares fit
    y ~ b0 + sum b_i x_i over the cases that did not fail.  For an (almost)
    linear response with independent inputs SRC_i^2 is the first-order Sobol
    index and R^2 says how linear it is; ``groups`` ({name: (start, stop)}
    columns, e.g. ``ParameterSpace.groups``) sums SRC^2 per distribution key.
    """
    y = result.values(output)
    x = result.parameters[~result.failed]
    sd_x = x.std(axis=0)
    sd_y = y.std()
    keep = sd_x > 0
    xs = (x[:, keep] - x[:, keep].mean(0)) / sd_x[keep]
    if sd_y == 0 or xs.shape[1] == 0:
        raise ValueError(f"output {output!r} or the inputs do not vary; no regression sensitivities")
    coef, *_ = np.linalg.lstsq(np.column_stack([np.ones(len(y)), xs]), (y - y.mean()) / sd_y, rcond=None)
    src = np.zeros(x.shape[1])
    src[keep] = coef[1:]
    fit = np.column_stack([np.ones(len(y)), xs]) @ coef
    r2 = 1 - np.mean(((y - y.mean()) / sd_y - fit) ** 2)
    names = result.parameter_names
    cols = sorted(({"parameter": n, "src": float(s)} for n, s in zip(names, src)), key=lambda c: -abs(c["src"]))
    out = {"output": output, "r2": float(r2), "columns": cols, "n": int(len(y))}
    if groups:
        g = {k: float(np.sum(src[a:b] ** 2)) for k, (a, b) in groups.items()}
        out["groups_src2"] = dict(sorted(g.items(), key=lambda kv: -kv[1]))
    return out
