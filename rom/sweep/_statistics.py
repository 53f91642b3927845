"""Summary statistics of sweep outputs, each with a confidence interval.

* mean: normal-approximation CI (z s / sqrt(n));
* percentiles: bootstrap CI (percentile method) or the distribution-free
  order-statistic CI (binomial ranks); ``method="auto"`` bootstraps up to
  2e5 samples and uses order statistics above (same coverage, O(n log n));
* exceedance P(X > threshold): Wilson score or Clopper-Pearson (exact) CI.

Inputs are 1-D arrays of finite values (the runner already removed failed
cases); NaN/inf raise ``ValueError``.
"""

from __future__ import annotations

import math

import numpy as np
from scipy import stats as _st

DEFAULT_PERCENTILES = (1.0, 5.0, 50.0, 95.0, 99.0)


def _values(x, name="values") -> np.ndarray:
    x = np.asarray(x, np.float64).reshape(-1)
    if x.size == 0:
        raise ValueError(f"{name} is empty (all cases failed?)")
    if not np.all(np.isfinite(x)):
        raise ValueError(f"{name} contains NaN or inf; drop failed cases first")
    return x


def _check_confidence(confidence):
    if not 0 < confidence < 1:
        raise ValueError(f"confidence must be in (0, 1), got {confidence!r}")


def mean_ci(x, confidence: float = 0.95) -> dict:
    x = _values(x)
    _check_confidence(confidence)
    n = x.size
    m = float(x.mean())
    s = float(x.std(ddof=1)) if n > 1 else 0.0
    h = float(_st.norm.ppf(0.5 + confidence / 2)) * s / math.sqrt(n)
    return {"value": m, "low": m - h, "high": m + h, "std": s, "n": n}


def percentiles_ci(x, qs, confidence: float = 0.95, method: str = "auto", n_boot: int = 200, seed: int = 0) -> list[dict]:
    """Several percentiles (0..100) with CIs; one bootstrap resampling serves them all."""
    x = _values(x)
    _check_confidence(confidence)
    qs = [float(q) for q in np.atleast_1d(qs)]
    if any(not 0 <= q <= 100 for q in qs):
        raise ValueError(f"percentiles must be in [0, 100], got {qs}")
    if method == "auto":
        method = "bootstrap" if x.size <= 200_000 else "order"
    values = np.percentile(x, qs)
    alpha = 1 - confidence
    if method == "bootstrap":
        rng = np.random.default_rng(seed)
        boots = np.empty((n_boot, len(qs)))
        for b in range(n_boot):
            boots[b] = np.percentile(x[rng.integers(0, x.size, x.size)], qs)
        lows, highs = np.percentile(boots, [100 * alpha / 2, 100 * (1 - alpha / 2)], axis=0)
    elif method == "order":
        n, xs = x.size, np.sort(x)
        lows, highs = [], []
        for q in qs:
            lo = int(_st.binom.ppf(alpha / 2, n, q / 100))
            hi = int(_st.binom.ppf(1 - alpha / 2, n, q / 100)) + 1
            lows.append(xs[min(max(lo - 1, 0), n - 1)])
            highs.append(xs[min(hi - 1, n - 1)])
    else:
        raise ValueError(f"method must be 'auto', 'bootstrap' or 'order', got {method!r}")
    return [
        {"value": float(v), "low": float(min(lo, v)), "high": float(max(hi, v)), "method": method}
        for v, lo, hi in zip(values, lows, highs)
    ]


def percentile_ci(x, q: float, confidence: float = 0.95, method: str = "auto", n_boot: int = 200, seed: int = 0) -> dict:
    """Percentile q (0..100) with a CI by bootstrap or order statistics."""
    return percentiles_ci(x, [q], confidence, method, n_boot, seed)[0]


def exceedance(x, threshold: float, confidence: float = 0.95, method: str = "wilson") -> dict:
    """P(X > threshold) with a Wilson-score or Clopper-Pearson CI."""
    x = _values(x)
    _check_confidence(confidence)
    n = x.size
    k = int(np.count_nonzero(x > threshold))
    p = k / n
    alpha = 1 - confidence
    if method == "wilson":
        z = float(_st.norm.ppf(1 - alpha / 2))
        den = 1 + z * z / n
        centre = (p + z * z / (2 * n)) / den
        half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
        low, high = max(0.0, centre - half), min(1.0, centre + half)
    elif method == "clopper-pearson":
        low = 0.0 if k == 0 else float(_st.beta.ppf(alpha / 2, k, n - k + 1))
        high = 1.0 if k == n else float(_st.beta.ppf(1 - alpha / 2, k + 1, n - k))
    else:
        raise ValueError(f"method must be 'wilson' or 'clopper-pearson', got {method!r}")
    return {"threshold": float(threshold), "probability": p, "low": low, "high": high, "count": k, "n": n, "method": method}


def summarize(x, percentiles=DEFAULT_PERCENTILES, threshold=None, confidence: float = 0.95,
              percentile_method: str = "auto", n_boot: int = 200, seed: int = 0) -> dict:
    """Mean, std, min/max, percentiles (with CIs) and optional exceedance, JSON-ready."""
    x = _values(x)
    out = {
        "n": int(x.size),
        "mean": mean_ci(x, confidence),
        "std": float(x.std(ddof=1)) if x.size > 1 else 0.0,
        "min": float(x.min()),
        "max": float(x.max()),
        "confidence": confidence,
        "percentiles": {
            f"p{q:g}": ci for q, ci in zip(percentiles, percentiles_ci(x, percentiles, confidence, percentile_method, n_boot, seed))
        },
    }
    if threshold is not None:
        out["exceedance"] = exceedance(x, threshold, confidence)
    return out
