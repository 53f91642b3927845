"""Failed cases of a sweep never leave a tail statistic silently.

A case that fails (a contact solve that does not converge, a non-finite output) has no output, and a
percentile of the others is taken from a trimmed sample.  Two remedies, used in this order by the
``python -m rom reproduce`` uncertainty stage:

* :func:`rerun_failed`: run the failed cases again with another scenario function (the same model at a
  finer time step, say) at exactly the sampled parameter values, and merge the ones that now succeed;
* :func:`percentile_bounds`: whatever still fails makes each percentile an interval: the failed cases'
  outputs are unknown, so the population percentile lies between the one with every failed case below
  all others and the one with every failed case above all others.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

from ._distributions import ParameterSpace
from ._runner import SweepResult, batched_scenario


def rerun_failed(result: SweepResult, scenario_fn, base, distributions, chunk_size: int = 64,
                 label: str = "rerun") -> SweepResult:
    """``result`` with its failed cases run again by ``scenario_fn`` at their sampled parameter values.

    ``base`` and ``distributions`` must be those of the sweep (they place the sampled columns; the
    parameter names are checked).  Cases that now succeed get the new outputs and are no longer failed;
    ``meta[label]`` records {"cases", "recovered", "still_failed", "indices"}.  Returns a new SweepResult
    (the input is not changed)."""
    space = ParameterSpace(base, distributions)
    if list(space.column_names) != list(result.parameter_names):
        raise ValueError(f"base/distributions give columns {space.column_names}, the sweep has "
                         f"{result.parameter_names}: pass the sweep's own base and distributions")
    idx = np.flatnonzero(result.failed)
    outputs = {k: np.array(v, copy=True) for k, v in result.outputs.items()}
    failed = result.failed.copy()
    recovered = 0
    if idx.size:
        run = jax.jit(lambda x: batched_scenario(scenario_fn)(jax.vmap(lambda r: space.insert(space.base, r))(x)))
        for a in range(0, idx.size, chunk_size):
            sel = idx[a:a + chunk_size]
            x = result.parameters[sel]
            pad = chunk_size - sel.size if idx.size > chunk_size else 0  # one compiled shape for every chunk
            xp = np.concatenate([x, np.repeat(x[-1:], pad, axis=0)]) if pad else x
            out = run(jnp.asarray(xp))
            bad = np.asarray(jnp.broadcast_to(jnp.asarray(out.get("failed", False), bool), (xp.shape[0],)))[:sel.size]
            vals = {k: np.asarray(out[k], np.float64)[:sel.size] for k in outputs}
            for v in vals.values():
                bad = bad | ~np.all(np.isfinite(v.reshape(sel.size, -1)), axis=1)
            ok = sel[~bad]
            for k in outputs:
                outputs[k][ok] = vals[k][~bad]
            failed[ok] = False
            recovered += int(ok.size)
    meta = dict(result.meta)
    meta[label] = {"cases": int(idx.size), "recovered": recovered, "still_failed": int(idx.size - recovered),
                   "indices": idx.tolist()}
    return dataclasses.replace(result, outputs=outputs, failed=failed, meta=meta)


def percentile_bounds(values, n_failed: int, q: float) -> dict:
    """The q-th percentile (0-100) of a sample of which ``n_failed`` members are unknown.

    ``values``: the known outputs (n - n_failed of them).  Returns {"value": percentile of the known values
    (what a sweep that drops its failures reports), "low", "high": the bounds of the percentile of all n
    (``high`` is +inf when the failed share exceeds 1 - q/100: the tail is then not known at all),
    "failed_share": n_failed / n, "is_bound": n_failed > 0}.  Bounds use NumPy's linear-interpolation
    percentile of the n-member sample with the failed members placed at -inf (low) or +inf (high)."""
    x = np.sort(np.asarray(values, np.float64).ravel())
    f = int(n_failed)
    if f < 0:
        raise ValueError(f"n_failed must be >= 0, got {n_failed!r}")
    if not 0.0 <= q <= 100.0:
        raise ValueError(f"q must be a percentile in [0, 100], got {q!r}")
    if x.size == 0:
        raise ValueError("no known values: every case failed")
    n = x.size + f
    value = float(np.percentile(x, q))
    if f == 0:
        return {"value": value, "low": value, "high": value, "failed_share": 0.0, "is_bound": False}
    # position of the percentile in the full sorted sample (linear interpolation, NumPy's default)
    h = (n - 1) * q / 100.0
    lo_i, hi_i = int(np.floor(h)), int(np.ceil(h))
    frac = h - lo_i

    def order_stat(i, failed_low):
        j = i - f if failed_low else i  # index among the known values
        if j < 0:
            return -np.inf
        if j >= x.size:
            return np.inf
        return float(x[j])

    def interp(failed_low):
        a, b = order_stat(lo_i, failed_low), order_stat(hi_i, failed_low)
        if frac == 0.0 or a == b:
            return a
        if a == -np.inf or b == np.inf:  # a failed value arbitrarily far out pulls the interpolation with it
            return a if a == -np.inf else b
        return a + frac * (b - a)

    return {"value": value, "low": float(interp(True)), "high": float(interp(False)), "failed_share": f / n,
            "is_bound": True}
