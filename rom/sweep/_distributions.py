"""Input distributions of a sweep and the unit-hypercube samplers behind them.

Every distribution is a map from independent unit-uniform numbers ``u`` in
(0, 1) to parameter values, ``x = g(u; theta)`` (inverse CDF; for the
multivariate normal ``mean + L ndtri(u)`` with ``L L^T = cov``).  Sampling the
unit cube once -- pseudo-randomly, by Latin hypercube or by a scrambled Sobol
sequence -- therefore serves every distribution, and because ``u`` does not
depend on ``theta``, ``d E[f(g(u; theta))] / d theta = E[d f / d theta]``
(the reparameterisation gradient used in :mod:`rom.sweep._sensitivity`).

Distributions are keyed by a parameter path (see :mod:`rom.sweep._paths`):
``{"mass": Normal(120.0, 5.0), "model.omega": Normal(std=..., cv=0.02),
"model": MultivariateNormal(cov=C)}``.  A parameter left as ``None`` (a mean,
a median, bounds) is taken from the base parameters, so ``Normal(cv=0.02)`` is
"2 % scatter about the nominal value".  ``MultivariateNormal`` targets any
sub-pytree flattened with ``jax.flatten_util.ravel_pytree`` (for a
:class:`rom.ModalROM` that is omega, zeta, phi, quadratic, cubic in field
order), or several paths joined by commas -- this is how the covariance of an
identification enters a sweep.
"""

from __future__ import annotations

import math
import warnings
from functools import partial
from typing import Optional

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax.core import Tracer
from jax.flatten_util import ravel_pytree
from jax.scipy.special import ndtri

from . import _paths

# u is kept inside [EPS, 1 - EPS] so ndtri stays finite (|z| <= 8.2).
EPS = 2.0**-53


def _opt(x):
    return None if x is None else jnp.asarray(x, jnp.float64)


def _filled(x: Optional[jax.Array], cls: str, name: str) -> jax.Array:
    """A parameter that ``resolve`` fills (transform and std read only resolved distributions)."""
    if x is None:
        raise ValueError(f"{cls}.{name} is not set: resolve the distribution against its base value first "
                         "(rom.sweep.ParameterSpace does)")
    return x


class AbstractDistribution(eqx.Module):
    """Maps a flat unit vector u (size,) to flat values (size,)."""

    def resolve(self, base_flat: jax.Array, shape: Optional[tuple[int, ...]]) -> "AbstractDistribution":
        """Fill parameters left as None from the base values; broadcast to flat (size,)."""
        raise NotImplementedError

    def transform(self, u):
        raise NotImplementedError

    def std(self):
        """Standard deviation per flat entry (resolved distributions only)."""
        raise NotImplementedError

    def median(self):
        return self.transform(jnp.full(self._size(), 0.5))

    def _size(self) -> int:
        return int(np.size(jax.tree.leaves(self)[0]))


def _flat(x, shape, size, name, cls):
    """Broadcast a distribution parameter to the target's shape, flattened to (size,)."""
    x = np.asarray(x, np.float64)
    target = shape if shape is not None else (size,)
    try:
        return jnp.asarray(np.broadcast_to(x, target).reshape(-1))
    except ValueError:
        raise ValueError(
            f"{cls}.{name} must be a scalar or broadcast to the target's shape {target}, got shape {x.shape}"
        ) from None


class Normal(AbstractDistribution):
    """x = mean + std z.  ``cv`` (coefficient of variation) gives std = cv |mean|."""

    mean: Optional[jax.Array] = None
    std_dev: Optional[jax.Array] = None
    cv: Optional[jax.Array] = None

    def __init__(self, mean=None, std=None, *, cv=None):
        if std is None and cv is None:
            raise ValueError("Normal needs std= (absolute) or cv= (relative to the mean)")
        self.mean, self.std_dev, self.cv = _opt(mean), _opt(std), _opt(cv)
        for name, v in (("std", self.std_dev), ("cv", self.cv)):
            if v is not None and not isinstance(v, Tracer) and not np.all(np.asarray(v) >= 0):
                raise ValueError(f"Normal {name} must be >= 0 (finite), got {np.asarray(v)}")

    def resolve(self, base_flat, shape):
        size = base_flat.size
        mean = base_flat if self.mean is None else _flat(self.mean, shape, size, "mean", "Normal")
        std = _flat(self.std_dev, shape, size, "std", "Normal") if self.std_dev is not None else (
            _flat(self.cv, shape, size, "cv", "Normal") * jnp.abs(mean))
        return Normal(mean, std)

    def transform(self, u):
        return _filled(self.mean, "Normal", "mean") + self.std() * ndtri(u)

    def std(self):
        return _filled(self.std_dev, "Normal", "std")


class LogNormal(AbstractDistribution):
    """x = median exp(sigma z): log x is normal; ``cv`` gives sigma = sqrt(log(1 + cv^2))."""

    median_: Optional[jax.Array] = None
    sigma: Optional[jax.Array] = None

    def __init__(self, median=None, sigma=None, *, cv=None):
        if (sigma is None) == (cv is None):
            raise ValueError("LogNormal needs exactly one of sigma= (std of log x) or cv= (coefficient of variation)")
        for name, v in (("cv", cv), ("sigma", sigma)):
            if v is not None and not isinstance(v, Tracer) and not np.all(np.asarray(v, np.float64) > 0):
                raise ValueError(f"LogNormal {name} must be > 0 (finite), got {np.asarray(v)}")
        if cv is not None:
            sigma = np.sqrt(np.log1p(np.asarray(cv, np.float64) ** 2))
        self.median_, self.sigma = _opt(median), _opt(sigma)
        if (
            self.median_ is not None
            and not isinstance(self.median_, Tracer)
            and np.any(np.asarray(self.median_) <= 0)
        ):
            raise ValueError(f"LogNormal median must be > 0, got {np.asarray(self.median_)}")

    def resolve(self, base_flat, shape):
        size = base_flat.size
        med = base_flat if self.median_ is None else _flat(self.median_, shape, size, "median", "LogNormal")
        if not isinstance(med, Tracer) and np.any(np.asarray(med) <= 0):
            raise ValueError(f"LogNormal median (default: the base value) must be > 0, got {np.asarray(med)}")
        return LogNormal(med, _flat(self.sigma, shape, size, "sigma", "LogNormal"))

    def _parameters(self) -> tuple[jax.Array, jax.Array]:
        return _filled(self.median_, "LogNormal", "median"), _filled(self.sigma, "LogNormal", "sigma")

    def transform(self, u):
        median, sigma = self._parameters()
        return median * jnp.exp(sigma * ndtri(u))

    def std(self):
        median, sigma = self._parameters()
        s2 = sigma**2
        return median * jnp.exp(s2 / 2) * jnp.sqrt(jnp.expm1(s2))


class Uniform(AbstractDistribution):
    """x = low + (high - low) u.  ``rel`` gives base (1 -+ rel)."""

    low: Optional[jax.Array] = None
    high: Optional[jax.Array] = None
    rel: Optional[jax.Array] = None

    def __init__(self, low=None, high=None, *, rel=None):
        if rel is None and (low is None or high is None):
            raise ValueError("Uniform needs low= and high=, or rel= (half width relative to the base value)")
        self.low, self.high, self.rel = _opt(low), _opt(high), _opt(rel)
        if self.rel is not None and not isinstance(self.rel, Tracer) and not np.all(np.asarray(self.rel) >= 0):
            raise ValueError(f"Uniform rel must be >= 0, got {np.asarray(self.rel)}")
        for name, v in (("low", self.low), ("high", self.high)):
            if v is not None and not isinstance(v, Tracer) and not np.all(np.isfinite(np.asarray(v))):
                raise ValueError(f"Uniform {name} must be finite, got {np.asarray(v)}")

    def resolve(self, base_flat, shape):
        size = base_flat.size
        if self.rel is not None:
            r = _flat(self.rel, shape, size, "rel", "Uniform") * jnp.abs(base_flat)
            low, high = base_flat - r, base_flat + r
        else:
            low = _flat(self.low, shape, size, "low", "Uniform")
            high = _flat(self.high, shape, size, "high", "Uniform")
        if not isinstance(low, Tracer) and np.any(np.asarray(high) < np.asarray(low)):
            raise ValueError("Uniform high must be >= low")
        return Uniform(low, high)

    def _bounds(self) -> tuple[jax.Array, jax.Array]:
        return _filled(self.low, "Uniform", "low"), _filled(self.high, "Uniform", "high")

    def transform(self, u):
        low, high = self._bounds()
        return low + (high - low) * u

    def std(self):
        low, high = self._bounds()
        return (high - low) / math.sqrt(12.0)


class MultivariateNormal(AbstractDistribution):
    """x = mean + L z, L L^T = cov, over the flattened target(s).

    Use :meth:`from_covariance` with the mean pytree and covariance of an
    identification.  ``cov`` must be symmetric positive semi-definite; a tiny
    diagonal jitter (1e-12 of each variance) makes semi-definite ones work.
    """

    mean: Optional[jax.Array] = None
    cov: Optional[jax.Array] = None

    def __init__(self, mean=None, cov=None):
        if cov is None:
            raise ValueError("MultivariateNormal needs cov= (a (D, D) covariance over the flattened target)")
        self.mean, self.cov = _opt(mean), _opt(cov)
        if not isinstance(self.cov, Tracer):
            c = np.asarray(self.cov)
            if c.ndim != 2 or c.shape[0] != c.shape[1]:
                raise ValueError(f"MultivariateNormal cov must be a square (D, D) matrix, got shape {c.shape}")
            if not np.allclose(c, c.T, rtol=1e-10, atol=1e-300):
                raise ValueError("MultivariateNormal cov must be symmetric")

    @classmethod
    def from_covariance(cls, mean_tree, cov):
        """Normal over a pytree: ``mean_tree`` flattened with ravel_pytree, ``cov`` over that vector."""
        flat, _ = ravel_pytree(mean_tree)
        return cls(np.asarray(flat), cov)

    def resolve(self, base_flat, shape):
        size = base_flat.size
        cov = _filled(self.cov, "MultivariateNormal", "cov")  # __init__ requires it
        if cov.shape != (size, size):
            raise ValueError(
                f"MultivariateNormal cov has shape {tuple(cov.shape)} but the flattened target has {size} entries"
            )
        mean = base_flat if self.mean is None else jnp.asarray(self.mean).reshape(-1)
        if mean.shape != (size,):
            raise ValueError(f"MultivariateNormal mean must have {size} entries, got {mean.shape}")
        c = np.asarray(self.cov)
        if np.linalg.eigvalsh((c + c.T) / 2).min() < -1e-9 * max(np.abs(np.diag(c)).max(), 1e-300):
            raise ValueError("MultivariateNormal cov must be positive semi-definite")
        return MultivariateNormal(mean, self.cov)

    def _chol(self):
        # Per-entry jitter (1e-12 of each variance) keeps semi-definite covariances factorable
        # without mixing the scales of, e.g., omega (1e4 rad^2/s^2) and zeta (1e-6).
        cov = _filled(self.cov, "MultivariateNormal", "cov")
        return jnp.linalg.cholesky(cov + jnp.diag(1e-12 * jnp.diag(cov) + 1e-300))

    def transform(self, u):
        return _filled(self.mean, "MultivariateNormal", "mean") + self._chol() @ ndtri(u)

    def std(self):
        return jnp.sqrt(jnp.diag(_filled(self.cov, "MultivariateNormal", "cov")))


# ---------------------------------------------------------------------------
# The space of sampled parameters: which flat unit columns go where.


class _Target(eqx.Module):
    paths: tuple = eqx.field(static=True)
    sizes: tuple = eqx.field(static=True)
    unravels: tuple = eqx.field(static=True)


class ParameterSpace:
    """Base parameters plus distributions keyed by path: x = transform(u), params = insert(base, x).

    Columns (the flat sampled values) are ordered by sorted distribution key
    (JAX's dict order), each key's block by its flattened target; their names
    (``column_names``) read like ``"model.omega[0]"``.
    """

    def __init__(self, base, distributions: dict):
        if not isinstance(distributions, dict) or not distributions:
            raise TypeError("distributions must be a non-empty dict {parameter path: distribution}")
        self.base = jax.tree.map(
            lambda x: jnp.asarray(x) if isinstance(x, (int, float, np.ndarray, np.generic, jax.Array)) else x, base
        )
        self.keys = tuple(sorted(distributions))
        resolved = {}
        targets = {}
        names: list[str] = []
        groups: list[tuple[int, int]] = []
        seen = set()
        col = 0
        for key in self.keys:
            dist = distributions[key]
            if not isinstance(dist, AbstractDistribution):
                raise TypeError(
                    f"distributions[{key!r}] must be a rom.sweep distribution (Normal, LogNormal, Uniform, MultivariateNormal), got {type(dist).__name__}"  # noqa: E501
                )
            paths = _paths.split_key(key)
            flats, sizes, unravels = [], [], []
            for p in paths:
                if p.text in seen:
                    raise ValueError(f"parameter {p.text!r} appears in more than one distribution key")
                seen.add(p.text)
                template = _paths.get(self.base, p)
                flat, unravel = ravel_pytree(template)
                if flat.size == 0:
                    raise ValueError(f"parameter path {p.text!r} addresses no numbers")
                flats.append(np.asarray(flat, np.float64))
                sizes.append(int(flat.size))
                unravels.append(unravel)
                names.extend(_column_names(p.text, template))
            shape = None
            if len(paths) == 1:
                t = _paths.get(self.base, paths[0])
                if isinstance(t, (jax.Array, np.ndarray)):
                    shape = tuple(t.shape)
            base_flat = jnp.asarray(np.concatenate(flats))
            resolved[key] = dist.resolve(base_flat, shape)
            targets[key] = _Target(tuple(p.text for p in paths), tuple(sizes), tuple(unravels))
            groups.append((col, col + int(base_flat.size)))
            col += int(base_flat.size)
        self.distributions = resolved
        self._targets = targets
        self.column_names = names
        self.groups = dict(zip(self.keys, groups))
        self.dim = col

    def transform(self, distributions, u):
        """Flat unit vector (dim,) -> flat values (dim,) (differentiable in the distributions)."""
        u = jnp.clip(u, EPS, 1.0 - EPS)
        parts = [distributions[k].transform(u[a:b]) for k, (a, b) in self.groups.items()]
        return jnp.concatenate(parts)

    def insert(self, base, x):
        """Base parameters with the sampled flat values x (dim,) put in place."""
        tree = base
        for k, (a, b) in self.groups.items():
            tgt = self._targets[k]
            seg = x[a:b]
            off = 0
            for path, size, unravel in zip(tgt.paths, tgt.sizes, tgt.unravels):
                tree = _paths.set(tree, _paths.Path(path), unravel(seg[off:off + size]))
                off += size
        return tree

    def std(self, distributions=None):
        d = self.distributions if distributions is None else distributions
        return jnp.concatenate([d[k].std() for k in self.keys])

    def nominal(self, distributions=None):
        """Values at u = 0.5 (the medians of every marginal)."""
        d = self.distributions if distributions is None else distributions
        return self.transform(d, jnp.full(self.dim, 0.5))


def _column_names(path: str, template) -> list[str]:
    leaves, _ = jax.tree_util.tree_flatten_with_path(template)
    out = []
    for kp, leaf in leaves:
        stem = path + "".join(
            f".{k.key}" if hasattr(k, "key") else f".{k.name}" if hasattr(k, "name") else f"[{k.idx}]" for k in kp
        )
        shape = np.shape(leaf)
        if shape == ():
            out.append(stem)
        else:
            out.extend(f"{stem}[{','.join(map(str, idx))}]" for idx in np.ndindex(*shape))
    return out


# ---------------------------------------------------------------------------
# Unit-hypercube samplers.

SAMPLERS = ("random", "lhs", "sobol")


@partial(jax.jit, static_argnums=2)
def _random_rows(seed, index, dim):
    key = jax.random.key(seed)
    return jax.vmap(lambda i: jax.random.uniform(jax.random.fold_in(key, i), (dim,), jnp.float64))(index)


class UnitSampler:
    """Rows [start, stop) of an N x dim design in (0, 1), independent of the chunking.

    * ``random``: row i from ``jax.random.fold_in(key(seed), i)`` -- reproducible per case.
    * ``lhs``: scipy Latin hypercube of all N rows (generated once, N x dim floats).
    * ``sobol``: scrambled Sobol sequence (scipy), fast-forwarded to ``start``.
    """

    def __init__(self, method: str, dim: int, n: int, seed: int = 0):
        if method not in SAMPLERS:
            raise ValueError(f"sampler must be one of {SAMPLERS}, got {method!r}")
        if not isinstance(seed, (int, np.integer)) or seed < 0:
            raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
        self.method, self.dim, self.n, self.seed = method, int(dim), int(n), int(seed)
        self._lhs = None

    def rows(self, start: int, stop: int) -> np.ndarray:
        from scipy.stats import qmc

        if self.method == "random":
            u = np.asarray(_random_rows(jnp.uint32(self.seed), jnp.arange(start, stop, dtype=jnp.uint32), self.dim))
        elif self.method == "lhs":
            if self._lhs is None:
                # seed=: scipy's signature names only rng=, but its _transition_to_rng decorator still takes the
                # legacy seed=, whose stream (not rng='s) the existing designs and results were drawn from
                self._lhs = qmc.LatinHypercube(d=self.dim, seed=self.seed).random(self.n)  # pyright: ignore[reportCallIssue]
            u = self._lhs[start:stop]
        else:
            # seed=: the legacy keyword, as for the Latin hypercube above
            eng = qmc.Sobol(d=self.dim, scramble=True, seed=self.seed)  # pyright: ignore[reportCallIssue]
            if start:
                eng.fast_forward(start)
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", UserWarning)  # balance properties want powers of 2
                u = eng.random(stop - start)
        return np.clip(u, EPS, 1.0 - EPS)
