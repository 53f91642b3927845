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
