"""Batched runs spread over every local device (CPU host devices or GPUs).

``sharded_vmap(fn)`` is ``vmap(fn)`` whose batch axis is split over all local
devices with ``shard_map``: each device runs the vmapped function on its slice.
Batches that do not divide evenly are padded with copies of the last case and
trimmed again, so results do not depend on the device count.
"""

from __future__ import annotations

from functools import partial

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec as P


def _mesh(devices=None) -> Mesh:
    devices = jax.local_devices() if devices is None else list(devices)
    return Mesh(np.array(devices), ("batch",))


def shard_batch(tree, devices=None):
    """Place a pytree whose leaves have a leading batch axis across devices."""
    mesh = _mesh(devices)
    sharding = NamedSharding(mesh, P("batch"))
    return jax.tree.map(lambda x: jax.device_put(x, sharding), tree)


def _batch_size(tree) -> int:
    sizes = {x.shape[0] for x in jax.tree.leaves(tree)}
    if len(sizes) != 1:
        raise ValueError(f"all batched inputs need the same leading batch size, got {sorted(sizes)}")
    return sizes.pop()


def sharded_vmap(fn, devices=None):
    """Return ``g(batched, shared)`` = ``vmap(fn, (0, None))`` split over devices.

    ``batched`` is a pytree whose array leaves carry a leading batch axis;
    ``shared`` is passed unbatched to every case.
    """
    mesh = _mesh(devices)
    n_dev = mesh.devices.size
    inner = jax.vmap(fn, in_axes=(0, None))

    @partial(jax.jit)
    def run_padded(batched, shared):
        mapped = jax.shard_map(
            lambda b, s: inner(b, s),
            mesh=mesh,
            in_specs=(P("batch"), P()),
            out_specs=P("batch"),
            check_vma=False,
        )
        return mapped(batched, shared)

    def run(batched, shared=None):
        n = _batch_size(batched)
        pad = (-n) % n_dev
        if pad:
            batched = jax.tree.map(
                lambda x: jnp.concatenate([x, jnp.repeat(x[-1:], pad, axis=0)]), batched
            )
        out = run_padded(batched, shared)
        return jax.tree.map(lambda x: x[:n], out) if pad else out

    return run


def shard_cases(fn, devices=None):
    """Return ``g(cases, shared)`` running a batch-native ``fn`` split over devices.

    ``fn(cases, shared)`` takes a pytree whose array leaves carry the cases on
    their LAST axis (the layout of batch-native :func:`integrators.integrate`)
    and returns a pytree of the same kind.  The case axis is padded to a
    multiple of the device count (copies of the last case) and trimmed again.
    """
    mesh = _mesh(devices)
    n_dev = mesh.devices.size
    compiled = {}

    def spec(x):
        return P(*([None] * (x.ndim - 1) + ["batch"]))

    def mapped_for(cases, shared):
        key = (jax.tree.structure(cases), tuple(x.ndim for x in jax.tree.leaves(cases)), jax.tree.structure(shared))
        if key not in compiled:
            local = jax.tree.map(lambda x: jax.ShapeDtypeStruct(x.shape[:-1] + (x.shape[-1] // n_dev,), x.dtype), cases)
            out_shape = jax.eval_shape(fn, local, shared)
            compiled[key] = jax.jit(
                jax.shard_map(
                    fn,
                    mesh=mesh,
                    in_specs=(jax.tree.map(spec, cases), P()),
                    out_specs=jax.tree.map(spec, out_shape),
                    check_vma=False,
                )
            )
        return compiled[key]

    def run(cases, shared=None):
        sizes = {x.shape[-1] for x in jax.tree.leaves(cases)}
        if len(sizes) != 1:
            raise ValueError(f"all case arrays need the same last-axis size, got {sorted(sizes)}")
        n = sizes.pop()
        pad = (-n) % n_dev
        if pad:
            cases = jax.tree.map(lambda x: jnp.concatenate([x, jnp.repeat(x[..., -1:], pad, axis=-1)], axis=-1), cases)
        out = mapped_for(cases, shared)(cases, shared)
        return jax.tree.map(lambda x: x[..., :n], out) if pad else out

    return run
