"""Run N cases of any scenario, streamed in chunks, sharded over devices, resumable.

A *scenario* is a pure JAX function ``params_pytree -> dict`` of outputs (scalars,
or small arrays such as a time history) plus a boolean ``"failed"`` flag (a
non-converged Newton solve, a contact failure, ...).  :func:`run_sweep` samples
the distributions (see :mod:`rom.sweep._distributions`), maps every chunk of
``chunk_size`` cases over all local devices with
:func:`integrators.sharded_vmap` (``shard_map`` on a 1-D device mesh), and
keeps only the chunk's outputs: memory is O(chunk_size) for the simulation and
O(N) for the scalar results.

With ``out_dir`` every finished chunk is written atomically as
``chunk_NNNNNN.npz`` (no pickles) and recorded in ``manifest.json``; a sweep
that is interrupted keeps those chunks, and calling ``run_sweep`` again with
the same arguments (``resume=True``) runs only the missing chunks.  Cases are
sampled per case index (not per chunk), so a resumed sweep gives the same
numbers as an uninterrupted one.  Cases whose ``failed`` flag is set, or whose
outputs are not finite, are counted, listed with their parameters, excluded
from the statistics with a warning -- and never stop the sweep.
"""

from __future__ import annotations

import hashlib
import io
import json
import resource
import sys
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Optional, Sequence

import jax
import jax.numpy as jnp
import numpy as np

import integrators as itg

from .._files import _write_now
from . import _statistics
from ._distributions import ParameterSpace, UnitSampler

MANIFEST = "manifest.json"
FORMAT = "rom-sweep/1"


def peak_memory_mb() -> float:
    """Peak resident memory of this process so far (resource.getrusage), MiB."""
    r = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return r / 1024.0 if sys.platform != "darwin" else r / 2**20


# ---------------------------------------------------------------------------
# The batched case evaluator shared by sweeps, Sobol designs and tornado runs.


# Compiled batch functions, reused by later sweeps of the same scenario and parameter structure
# (the values of the base parameters and distributions are arguments, not constants).
_COMPILED: dict = {}


def _structure(tree) -> str:
    leaves, treedef = jax.tree.flatten(tree)
    return str(treedef) + str([(np.shape(x), str(getattr(x, "dtype", type(x)))) for x in leaves])


def _cache_key(scenario_fn, space, outputs, chunk_size, devices):
    try:
        hash(scenario_fn)
        ident = scenario_fn
    except TypeError:  # e.g. an equinox Module holding arrays: its content hash instead
        ident = scenario_digest(scenario_fn)
    return (ident, space.keys, tuple(space.column_names), _structure(space.base),
            _structure(space.distributions), tuple(outputs), int(chunk_size), tuple(d.id for d in devices))


def batched_scenario(scenario_fn: Callable) -> Callable:
    """The scenario as a function of a batch of parameter pytrees (leading case axis on every leaf).

    A scenario marked ``scenario_fn.batch_native = True`` already takes such batches (and
    runs them faster than ``vmap`` over single cases would: e.g. the drop, whose time
    stepping keeps the cases on the arrays' last axis); any other is vmapped.
    """
    return scenario_fn if getattr(scenario_fn, "batch_native", False) else jax.vmap(scenario_fn)


def case_parameters(space: ParameterSpace, u, distributions, base):
    """(parameter pytrees, sampled values) of unit rows u (B, dim), both with a leading case axis."""
    x = jax.vmap(lambda row: space.transform(distributions, row))(u)
    return jax.vmap(lambda xx: space.insert(base, xx))(x), x


def scenario_outputs(scenario_fn: Callable, base_params_pytree) -> dict:
    """{output name: shape per case} of a scenario at its base parameters (traced, not run), "failed" excluded."""
    if not callable(scenario_fn):
        raise TypeError(f"scenario_fn must be a function params -> dict of outputs, got {type(scenario_fn).__name__}")
    probe = jax.eval_shape(scenario_fn, base_params_pytree)
    if not isinstance(probe, dict):
        raise TypeError(f"scenario_fn must return a dict of outputs (plus 'failed'), got {type(probe).__name__}")
    return {k: tuple(v.shape) for k, v in probe.items() if k != "failed"}


class CaseEvaluator:
    """u rows (B, dim) -> outputs, failed flags and sampled values, B split over devices.

    Rows are padded to a fixed ``chunk_size`` (copies of the last row, then
    trimmed) so every chunk reuses one compiled program.  Each device runs its
    share ``scenario_fn.preferred_chunk`` cases at a time when the scenario names
    one (a cache-sized batch for time-stepping scenarios).
    """

    def __init__(self, scenario_fn: Callable, space: ParameterSpace, outputs: Optional[Sequence[str]],
                 chunk_size: int, devices=None):
        if not callable(scenario_fn):
            raise TypeError(
                f"scenario_fn must be a function params -> dict of outputs, got {type(scenario_fn).__name__}"
            )
        if not isinstance(chunk_size, (int, np.integer)) or chunk_size < 1:
            raise ValueError(f"chunk_size must be a positive integer, got {chunk_size!r}")
        self.space = space
        self.scenario_fn = scenario_fn
        self.devices = list(jax.local_devices() if devices is None else devices)
        n_dev = len(self.devices)
        # A multiple of the device count: no device idles on padding.
        self.chunk_size = int(-(-int(chunk_size) // n_dev) * n_dev)
        probe = jax.eval_shape(lambda u: scenario_fn(space.insert(space.base, space.transform(space.distributions, u))),
                               jax.ShapeDtypeStruct((space.dim,), jnp.float64))
        if not isinstance(probe, dict):
            raise TypeError(f"scenario_fn must return a dict of outputs (plus 'failed'), got {type(probe).__name__}")
        available = [k for k in probe if k != "failed"]
        if outputs is None:
            outputs = available
        outputs = list(outputs)
        unknown = [k for k in outputs if k not in probe or k == "failed"]
        if unknown:
            raise ValueError(f"outputs {unknown} are not produced by the scenario; it gives {available}")
        if not outputs:
            raise ValueError("outputs must name at least one output of the scenario")
        self.outputs = outputs
        self.output_shapes = {k: tuple(probe[k].shape) for k in outputs}
        self.has_failed_flag = "failed" in probe
        # Every scalar output is compiled in (cheap), so later sweeps, Sobol designs and tornado runs
        # asking for other scalar outputs of the same scenario reuse the compiled batch.
        names = sorted(set(outputs) | {k for k in available if tuple(probe[k].shape) == ()})

        run_batch = batched_scenario(scenario_fn)

        def cases(u, shared):
            params, x = case_parameters(space, u, *shared)
            out = run_batch(params)
            res = {k: jnp.asarray(out[k], jnp.float64) for k in names}
            flag = jnp.broadcast_to(jnp.asarray(out.get("failed", False), bool), (u.shape[0],))
            return res, flag, x

        key = _cache_key(scenario_fn, space, names, self.chunk_size, self.devices)
        run = _COMPILED.get(key) if key is not None else None
        if run is None:
            run = itg.sharded_vmap(cases, self.devices, batched=True,
                                   chunk=getattr(scenario_fn, "preferred_chunk", None))
            if key is not None:
                if len(_COMPILED) >= 32:
                    _COMPILED.pop(next(iter(_COMPILED)))
                _COMPILED[key] = run
        self._run = run

    def __call__(self, u: np.ndarray, distributions=None, base=None):
        n = u.shape[0]
        if n > self.chunk_size:
            raise ValueError(f"at most chunk_size={self.chunk_size} rows per call, got {n}")
        if n < self.chunk_size:
            u = np.concatenate([u, np.repeat(u[-1:], self.chunk_size - n, axis=0)])
        shared = (self.space.distributions if distributions is None else distributions,
                  self.space.base if base is None else base)
        res, flag, x = self._run(jnp.asarray(u), shared)
        res = {k: np.asarray(res[k])[:n] for k in self.outputs}
        bad = np.asarray(flag)[:n].copy()
        for v in res.values():
            bad |= ~np.all(np.isfinite(v.reshape(n, -1)), axis=1)
        return res, bad, np.asarray(x)[:n]

    def evaluate(self, u: np.ndarray, progress: bool = False, desc: str = "cases"):
        """All rows of u, chunk by chunk (in memory)."""
        outs = {k: [] for k in self.outputs}
        bads, xs = [], []
        bar = _bar(u.shape[0], progress, desc)
        for a in range(0, u.shape[0], self.chunk_size):
            res, bad, x = self(u[a:a + self.chunk_size])
            for k in outs:
                outs[k].append(res[k])
            bads.append(bad)
            xs.append(x)
            bar.update(bad.size)
        bar.close()
        return {k: np.concatenate(v) for k, v in outs.items()}, np.concatenate(bads), np.concatenate(xs)


def _bar(total, progress, desc, initial=0):
    from tqdm.auto import tqdm

    return tqdm(total=total, initial=initial, unit="case", unit_scale=True, desc=desc,
                disable=not progress, dynamic_ncols=True, leave=False)


# ---------------------------------------------------------------------------
# Results.


@dataclass
class SweepResult:
    """Outputs of every case (failed ones included, flagged), the sampled values and timing."""

    outputs: dict
    failed: np.ndarray
    parameters: np.ndarray
    parameter_names: list
    n: int
    seconds: float
    cases_per_second: float
    peak_memory_mb: float
    chunks_run: int
    chunks_resumed: int
    meta: dict = field(default_factory=dict)

    @property
    def n_failed(self) -> int:
        return int(np.count_nonzero(self.failed))

    def values(self, name: str) -> np.ndarray:
        """Output ``name`` of the cases that did not fail."""
        if name not in self.outputs:
            raise ValueError(f"unknown output {name!r}; have {sorted(self.outputs)}")
        return self.outputs[name][~self.failed]

    def failed_cases(self, limit: Optional[int] = None) -> list:
        idx = np.flatnonzero(self.failed)
        if limit is not None:
            idx = idx[:limit]
        return [
            {"index": int(i), "parameters": dict(zip(self.parameter_names, map(float, self.parameters[i])))}
            for i in idx
        ]

    def statistics(self, name: str, threshold=None, percentiles=_statistics.DEFAULT_PERCENTILES,
                   confidence: float = 0.95, **kw) -> dict:
        if self.outputs[name].ndim != 1:
            raise ValueError(
                f"output {name!r} is not scalar per case (shape {self.outputs[name].shape[1:]}); summarise it yourself"
            )
        return _statistics.summarize(self.values(name), percentiles, threshold, confidence, **kw)

    def summary(self, thresholds: Optional[dict] = None, percentiles=_statistics.DEFAULT_PERCENTILES,
                confidence: float = 0.95, max_failed_listed: int = 100) -> dict:
        """JSON-ready: counts, timing, per-output statistics, the failed cases (first ``max_failed_listed``)."""
        thresholds = thresholds or {}
        stats = {k: self.statistics(k, thresholds.get(k), percentiles, confidence)
                 for k, v in self.outputs.items() if v.ndim == 1 and self.n_failed < self.n}
        return {
            "cases": self.n,
            "failed": self.n_failed,
            "seconds": round(self.seconds, 4),
            "cases_per_second": self.cases_per_second,
            "peak_memory_mb": round(self.peak_memory_mb, 1),
            "chunks_run": self.chunks_run,
            "chunks_resumed": self.chunks_resumed,
            "statistics": stats,
            "failed_cases": self.failed_cases(max_failed_listed),
            "meta": self.meta,
        }


# ---------------------------------------------------------------------------
# Fingerprint and files.


def _digest_tree(h, tree):
    leaves, treedef = jax.tree.flatten(tree)
    h.update(_ADDRESS.sub("", str(treedef)).encode())  # static fields are in the treedef
    for leaf in leaves:
        _digest_value(h, leaf, set())


_ADDRESS = __import__("re").compile(r" at 0x[0-9a-fA-F]+")


def _digest_code(h, code, seen):
    h.update(code.co_code)
    h.update(repr(code.co_names).encode())
    for c in code.co_consts:
        if hasattr(c, "co_code"):
            _digest_code(h, c, seen)
        else:
            _digest_value(h, c, seen)


def _digest_value(h, x, seen: set):
    """Feed everything that determines ``x``'s behaviour into ``h``: stable across processes (no ids)."""
    import dataclasses
    import types

    h.update(type(x).__qualname__.encode())
    if x is None or isinstance(x, (bool, int, float, complex, str, bytes)):
        h.update(repr(x).encode())
        return
    if isinstance(x, (np.ndarray, np.generic, jax.Array)):
        a = np.asarray(x)
        h.update(str(a.dtype).encode() + str(a.shape).encode())
        h.update(np.ascontiguousarray(a).tobytes())
        return
    if id(x) in seen:
        h.update(b"<cycle>")
        return
    seen = seen | {id(x)}
    if isinstance(x, (list, tuple)):
        for v in x:
            _digest_value(h, v, seen)
        return
    if isinstance(x, dict):
        for k in sorted(x, key=repr):
            h.update(repr(k).encode())
            _digest_value(h, x[k], seen)
        return
    if isinstance(x, (types.FunctionType, types.MethodType)):
        fn = x.__func__ if isinstance(x, types.MethodType) else x
        h.update(f"{fn.__module__}.{fn.__qualname__}".encode())
        _digest_code(h, fn.__code__, seen)
        _digest_value(h, fn.__defaults__, seen)
        _digest_value(h, fn.__kwdefaults__, seen)
        for cell in fn.__closure__ or ():
            try:
                _digest_value(h, cell.cell_contents, seen)
            except ValueError:  # an empty cell
                h.update(b"<empty>")
        _digest_value(h, {k: v for k, v in vars(fn).items() if not k.startswith("__")}, seen)
        if isinstance(x, types.MethodType):
            _digest_value(h, x.__self__, seen)
        return
    if isinstance(x, types.ModuleType):
        h.update(x.__name__.encode())
        return
    if isinstance(x, type):
        h.update(f"{x.__module__}.{x.__qualname__}".encode())
        return
    leaves, treedef = jax.tree.flatten(x)
    if not (len(leaves) == 1 and leaves[0] is x):  # a pytree node (equinox Module, ...): its static fields and leaves
        h.update(_ADDRESS.sub("", str(treedef)).encode())
        for leaf in leaves:
            _digest_value(h, leaf, seen)
        return
    if dataclasses.is_dataclass(x):
        for f in dataclasses.fields(x):
            h.update(f.name.encode())
            _digest_value(h, getattr(x, f.name), seen)
        return
    if hasattr(x, "__dict__"):
        _digest_value(h, vars(x), seen)
        return
    h.update(_ADDRESS.sub("", repr(x)).encode())


def scenario_digest(scenario_fn) -> str:
    """Content hash of a scenario: the function's identity and code, everything it closes over
    (settings, set-ups, models: their whole pytree and static configuration) and its attributes."""
    h = hashlib.sha256()
    _digest_value(h, scenario_fn, set())
    if callable(scenario_fn) and not hasattr(scenario_fn, "__code__") and hasattr(type(scenario_fn), "__call__"):
        _digest_value(h, type(scenario_fn).__call__, set())  # a callable object: its class's code too
    return h.hexdigest()


def sweep_fingerprint(scenario_name, space, n, chunk_size, sampler, seed, outputs, scenario_fn=None) -> str:
    """What determines a sweep's numbers: scenario (name, content hash), package version, parameter
    space (base values, distributions), case count, chunking, sampler and seed, outputs."""
    from .._files import package_version

    h = hashlib.sha256()
    h.update(json.dumps([FORMAT, scenario_name, int(n), int(chunk_size), sampler, int(seed), list(outputs),
                         space.column_names, package_version()]).encode())
    _digest_tree(h, space.base)
    _digest_tree(h, space.distributions)
    if scenario_fn is not None:
        h.update(scenario_digest(scenario_fn).encode())
    return h.hexdigest()


def _chunk_name(i: int) -> str:
    return f"chunk_{i:06d}.npz"


def _write_chunk(path: Path, start, res, bad, x):
    buf = io.BytesIO()
    arrays = {"index": np.arange(start, start + bad.size, dtype=np.int64), "failed": bad, "parameters": x}
    arrays.update({f"out_{k}": v for k, v in res.items()})
    np.savez(buf, **arrays)
    _write_now(path, buf.getvalue())  # resume state: written as it goes, never held by an OutputSet


def _read_chunk(path: Path, outputs):
    with np.load(path, allow_pickle=False) as z:
        return {k: z[f"out_{k}"] for k in outputs}, z["failed"], z["parameters"]


def _clear(out_dir: Path) -> int:
    """Remove a sweep's chunk files and manifests (and stale temporary files); returns the chunk count."""
    chunks = list(out_dir.glob("chunk_*.npz"))
    for p in [*chunks, *out_dir.glob("manifest*.json")]:
        p.unlink()
    _clear_temporaries(out_dir)
    return len(chunks)


def _clear_temporaries(out_dir: Path) -> None:
    """Temporary files of writes a killed process never renamed (never read: safe to drop)."""
    for p in [*out_dir.glob(".chunk_*.tmp"), *out_dir.glob(".manifest*.tmp")]:
        p.unlink(missing_ok=True)


# ---------------------------------------------------------------------------


def run_sweep(
    scenario_fn: Callable,
    base_params_pytree,
    distributions: dict,
    n: int,
    outputs: Optional[Sequence[str]] = None,
    chunk_size: int = 4096,
    out_dir=None,
    resume: bool = True,
    devices=None,
    progress: bool = True,
    *,
    sampler: str = "random",
    seed: int = 0,
    overwrite: bool = False,
    scenario_name: Optional[str] = None,
    on_chunk: Optional[Callable] = None,
    warn_failed: bool = True,
    process: Optional[tuple] = None,
) -> SweepResult:
    """Run ``n`` sampled cases of ``scenario_fn`` and collect ``outputs``.

    Args:
        scenario_fn: pure JAX ``params -> {"output": scalar, ..., "failed": bool}``.
        base_params_pytree: nominal parameters (nested dicts / equinox modules of arrays).
        distributions: ``{path: distribution}`` (see :mod:`rom.sweep._distributions`).
        n: number of cases.
        outputs: names to keep (default: all but ``failed``).
        chunk_size: cases per compiled batch (rounded up to a multiple of the device count).
        out_dir: folder for chunk files and ``manifest.json`` (None: in memory only).
        resume: continue a sweep found in ``out_dir`` with the same fingerprint.
        devices: devices to shard over (default: all local devices).
        progress: tqdm bar with cases/s.
        sampler: ``"random"``, ``"lhs"`` or ``"sobol"``; seed: its seed.
        overwrite: replace a different (or, with ``resume=False``, any) sweep in ``out_dir``.
        scenario_name: recorded in the manifest and fingerprint (default: the function's name).
        on_chunk: called as ``on_chunk(chunk_index, n_done)`` after each finished chunk.
        process: ``(k, P)``: run only chunks i with i % P == k (one slice per process of a multi-host
            job, all writing into one shared ``out_dir``; its manifest is ``manifest.p<k>.json``).
            The result then holds that slice's cases only (``meta["case_index"]``);
            :func:`load_sweep` assembles the whole sweep from the folder.
    """
    if not isinstance(n, (int, np.integer)) or n < 1:
        raise ValueError(f"n must be a positive integer number of cases, got {n!r}")
    t_start = time.perf_counter()
    space = ParameterSpace(base_params_pytree, distributions)
    ev = CaseEvaluator(scenario_fn, space, outputs, chunk_size, devices)
    chunk = ev.chunk_size
    n_chunks = -(-int(n) // chunk)
    units = UnitSampler(sampler, space.dim, n, seed)
    name = scenario_name or getattr(scenario_fn, "__qualname__", type(scenario_fn).__name__)
    fingerprint = sweep_fingerprint(name, space, n, chunk, sampler, seed, ev.outputs, scenario_fn)

    k_proc, n_proc = (0, 1) if process is None else (int(process[0]), int(process[1]))
    if not (n_proc >= 1 and 0 <= k_proc < n_proc):
        raise ValueError(f"process must be (index, count) with 0 <= index < count, got {process!r}")
    mine = [i for i in range(n_chunks) if i % n_proc == k_proc]
    done: dict[int, str] = {}
    manifest = None
    if out_dir is not None:
        out_dir = Path(out_dir)
        out_dir.mkdir(parents=True, exist_ok=True)
        mpath = out_dir / (MANIFEST if n_proc == 1 else f"manifest.p{k_proc}.json")
        discarded = None
        if mpath.exists():
            try:
                old = json.loads(mpath.read_text())
                if not isinstance(old, dict):
                    raise ValueError("not a JSON object")
            except ValueError as exc:
                if not overwrite:
                    raise ValueError(f"{mpath}: unreadable sweep manifest ({exc}); pass overwrite=True "
                                     "(CLI: --overwrite) to start again") from None
                old = {}
            same = old.get("fingerprint") == fingerprint
            if same and resume:
                _clear_temporaries(out_dir)
                done = {
                    int(k): v for k, v in old.get("chunks", {}).items() if (out_dir / v).exists() and int(k) in mine
                }
            elif overwrite:
                discarded = {"chunks": _clear(out_dir), "fingerprint": old.get("fingerprint"),
                             "same_settings": same}
            else:
                why = ("was made with different settings (scenario, its configuration, parameters, n, chunking, "
                       "sampler, seed, outputs or package version)" if not same else "exists and resume=False")
                raise FileExistsError(f"{mpath}: a sweep there {why}; pass overwrite=True (CLI: --overwrite) to "
                                      "discard it and start again")
        manifest = {
            "format": FORMAT, "scenario": name, "fingerprint": fingerprint, "n": int(n), "chunk_size": chunk,
            "n_chunks": n_chunks, "sampler": sampler, "seed": int(seed), "outputs": ev.outputs,
            "parameter_names": space.column_names, "devices": [str(d) for d in ev.devices],
            "chunks": {str(k): v for k, v in sorted(done.items())}, "complete": False,
            "process": [k_proc, n_proc],
        }
        _write_now(mpath, (json.dumps(manifest, indent=1) + "\n").encode())
        mname = mpath.name

    res_all = {k: np.empty((n,) + ev.output_shapes[k]) for k in ev.outputs}
    bad_all = np.zeros(n, bool)
    x_all = np.empty((n, space.dim))
    for i, fname in done.items():
        assert out_dir is not None  # done lists chunks found there
        a = i * chunk
        res, bad, x = _read_chunk(out_dir / fname, ev.outputs)
        for k in ev.outputs:
            res_all[k][a:a + bad.size] = res[k]
        bad_all[a:a + bad.size], x_all[a:a + bad.size] = bad, x

    n_resumed = sum(min(chunk, n - i * chunk) for i in done)
    n_mine = sum(min(chunk, n - i * chunk) for i in mine)
    bar = _bar(n_mine, progress, name, initial=n_resumed)
    t_first = None
    ran = 0
    cases_after_first = 0
    t_after_first = 0.0
    try:
        for i in mine:
            if i in done:
                continue
            t0 = time.perf_counter()
            a, b = i * chunk, min(n, (i + 1) * chunk)
            res, bad, x = ev(units.rows(a, b))
            for k in ev.outputs:
                res_all[k][a:b] = res[k]
            bad_all[a:b], x_all[a:b] = bad, x
            if out_dir is not None:
                assert manifest is not None  # made with out_dir
                _write_chunk(out_dir / _chunk_name(i), a, res, bad, x)
                manifest["chunks"][str(i)] = _chunk_name(i)
                _write_now(out_dir / mname, (json.dumps(manifest, indent=1) + "\n").encode())
            dt = time.perf_counter() - t0
            if t_first is None:
                t_first = dt
            else:
                cases_after_first += b - a
                t_after_first += dt
            ran += 1
            bar.update(b - a)
            bar.set_postfix(failed=int(bad_all[:b].sum()), refresh=False)
            if on_chunk is not None:
                on_chunk(i, b)
    finally:
        bar.close()
    seconds = time.perf_counter() - t_start
    n_run = n_mine - n_resumed
    case_index = None
    if n_proc > 1:
        case_index = (
            np.concatenate([np.arange(i * chunk, min(n, (i + 1) * chunk)) for i in mine]) if mine else np.zeros(0, int)
        )
        res_all = {k: v[case_index] for k, v in res_all.items()}
        bad_all, x_all = bad_all[case_index], x_all[case_index]
    # Steady-state rate (first chunk includes compilation) when there is more than one chunk.
    rate = cases_after_first / t_after_first if t_after_first > 0 else (n_run / seconds if n_run else float("nan"))
    result = SweepResult(
        outputs=res_all, failed=bad_all, parameters=x_all, parameter_names=space.column_names, n=int(bad_all.size),
        seconds=seconds, cases_per_second=float(rate), peak_memory_mb=peak_memory_mb(), chunks_run=ran,
        chunks_resumed=len(done),
        meta={"scenario": name, "sampler": sampler, "seed": int(seed), "chunk_size": chunk,
              "devices": len(ev.devices), "first_chunk_seconds": t_first, "fingerprint": fingerprint,
              "process": [k_proc, n_proc], "case_index": None if case_index is None else case_index.tolist(),
              "discarded": None if out_dir is None else discarded},
    )
    if out_dir is not None:
        assert manifest is not None  # made with out_dir
        manifest["complete"] = True
        manifest["failed"] = result.n_failed
        _write_now(out_dir / mname, (json.dumps(manifest, indent=1) + "\n").encode())
    if result.n_failed and warn_failed:
        first = result.failed_cases(3)
        warnings.warn(
            f"{result.n_failed} of {result.n} cases failed (solver/contact flag or non-finite output); they are "
            f"excluded from the statistics. First: {first}", RuntimeWarning, stacklevel=2,
        )
    return result


def load_sweep(out_dir) -> SweepResult:
    """The whole sweep from a folder written by :func:`run_sweep` (one or several processes).

    Raises ``ValueError`` naming the missing chunks if it is not complete.
    """
    out_dir = Path(out_dir)
    manifests = sorted(out_dir.glob("manifest*.json"))
    if not manifests:
        raise FileNotFoundError(f"{out_dir}: no manifest.json (not a sweep folder)")
    infos = [json.loads(m.read_text()) for m in manifests]
    prints = {m.get("fingerprint") for m in infos}
    if len(prints) != 1:
        raise ValueError(f"{out_dir}: manifests of different sweeps ({len(prints)} fingerprints)")
    info = infos[0]
    n, chunk, outputs = info["n"], info["chunk_size"], info["outputs"]
    files = {}
    for m in infos:
        files.update({int(k): v for k, v in m["chunks"].items()})
    missing = [i for i in range(info["n_chunks"]) if i not in files or not (out_dir / files[i]).exists()]
    if missing:
        raise ValueError(
            f"{out_dir}: sweep incomplete, missing chunks {missing[:20]}{' ...' if len(missing) > 20 else ''}"
        )
    parts = [_read_chunk(out_dir / files[i], outputs) for i in range(info["n_chunks"])]
    res = {k: np.concatenate([p[0][k] for p in parts]) for k in outputs}
    bad = np.concatenate([p[1] for p in parts])
    x = np.concatenate([p[2] for p in parts])
    if bad.size != n:
        raise ValueError(f"{out_dir}: chunks hold {bad.size} cases, the manifest says {n}")
    return SweepResult(
        res,
        bad,
        x,
        info["parameter_names"],
        n,
        float("nan"),
        float("nan"),
        peak_memory_mb(),
        0,
        info["n_chunks"],
        meta={
            "scenario": info["scenario"],
            "sampler": info["sampler"],
            "seed": info["seed"],
            "chunk_size": chunk,
            "fingerprint": info["fingerprint"],
        },
    )
