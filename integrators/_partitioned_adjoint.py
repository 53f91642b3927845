"""The discrete adjoint of :func:`integrators.integrate_partitioned` (``adjoint=DiscreteAdjoint()``).

A custom VJP over the whole run.  The forward pass runs the steps in blocks of about sqrt(n_steps)
and keeps each block's starting carry (state, controller state, frozen flag, the solver's memory);
the reverse pass goes through the blocks last to first: it re-runs a block's steps from its start
(their iterations, no derivatives), then goes back through them, one vector-Jacobian product per
step of :meth:`PartitionedRun.solved_step` -- the controller, the solver's ``solved_step`` at the
step's converged unknowns (the implicit-function theorem for an implicit step, the plain step for an
explicit one), the freeze rule with the forward run's frozen flag, the record.  Memory besides the
outputs: O(sqrt(n_steps)) carries, never one per step.
"""

from __future__ import annotations

import dataclasses
import math
from typing import TYPE_CHECKING

import equinox as eqx
import jax
import jax.numpy as jnp

from ._tree import add_trees, inexact, or_zeros, zeros_like_tree

if TYPE_CHECKING:  # _partitioned imports this module
    from ._partitioned import PartitionedRun, PartitionedState


def block_layout(n_steps: int) -> tuple[int, int]:
    """(steps per block, blocks) of the reverse pass: about sqrt(n_steps) each (carries kept and steps re-run
    balance); a divisor of n_steps near it where there is one, else the last block is padded."""
    root = math.isqrt(n_steps - 1) + 1  # ceil(sqrt(n_steps))
    for d in range(root):  # the divisor nearest to the root, within a factor of two
        for length in (root - d, root + d):
            if root // 2 <= length <= 2 * root and length >= 1 and n_steps % length == 0:
                return length, n_steps // length
    return root, -(-n_steps // root)


def _padded(run: PartitionedRun, fn, skip, step_of=lambda x: x):
    """``fn(carry, x)`` for the steps of the run, ``skip(carry, x)`` for the padding after its last step
    (``step_of(x)``: the step number).

    One block body serves every block (the reverse pass's program is traced once); without padding no
    branch at all."""
    length, n_blocks = block_layout(run.n_steps)
    if length * n_blocks == run.n_steps:
        return fn
    return lambda carry, x: jax.lax.cond(step_of(x) < run.n_steps, fn, skip, carry, x)


def _blocks(run: PartitionedRun, carry0, keep_starts: bool):
    """All steps in blocks: (last carry, stacked outputs, the blocks' start carries or None)."""
    length, n_blocks = block_layout(run.n_steps)
    outputs_like = jax.eval_shape(lambda: run.step(carry0, jnp.array(0))[1])

    def skip(carry, k):
        return carry, jax.tree.map(lambda x: jnp.zeros(x.shape, x.dtype), outputs_like)

    step = _padded(run, lambda carry, k: run.step(carry, k)[:2], skip)

    def block(carry, i):
        last, outputs = jax.lax.scan(step, carry, i * length + jnp.arange(length))
        return last, (outputs, carry if keep_starts else None)

    carry, (outputs, starts) = jax.lax.scan(block, carry0, jnp.arange(n_blocks))
    outputs = jax.tree.map(lambda x: x.reshape((n_blocks * length,) + x.shape[2:])[:run.n_steps], outputs)
    return carry, outputs, starts


def discrete_partitioned(run: PartitionedRun, state0: PartitionedState, c0):
    """(end state, end controller state, per-step outputs) of ``run`` from ``state0``, ``c0``; reverse mode by
    the discrete adjoint (module docstring)."""
    return _discrete((run, state0, c0))


@eqx.filter_custom_vjp
def _discrete(diff):
    run, state0, c0 = diff
    (end, c_end, _, _), outputs, _ = _blocks(run, run.initial_carry(state0, c0), keep_starts=False)
    return end, c_end, outputs


@_discrete.def_fwd
def _discrete_fwd(perturbed, diff):
    run, state0, c0 = diff
    (end, c_end, _, _), outputs, starts = _blocks(run, run.initial_carry(state0, c0), keep_starts=True)
    frozen = outputs[4]
    return (end, c_end, outputs), (starts, frozen)


@_discrete.def_bwd
def _discrete_bwd(residuals, grad_obj, perturbed, diff):
    starts, frozen = residuals
    run, state0, c0 = diff
    run = dataclasses.replace(run, progress=False)  # the re-run reports nothing
    g_end, g_c_end, g_outputs = grad_obj
    run_dyn, run_static = inexact(run)
    length, n_blocks = block_layout(run.n_steps)
    total = length * n_blocks

    # cotangents of the outputs that carry them: the records and the controller states before each step,
    # zero on the padding after the last step
    one_record = jax.eval_shape(lambda: inexact(run.step(run.initial_carry(state0, c0), jnp.array(0))[1][0])[0])
    per_step = jax.tree.map(lambda x: jax.ShapeDtypeStruct((run.n_steps,) + x.shape, x.dtype),
                            (one_record, inexact(c0)[0]))
    g_records, g_c_states = (None, None) if g_outputs is None else g_outputs[:2]
    g_steps = or_zeros((None if g_records is None else inexact(g_records)[0],
                         None if g_c_states is None else inexact(g_c_states)[0]), per_step)
    pad = total - run.n_steps
    g_steps, frozen = jax.tree.map(lambda x: jnp.concatenate([x, jnp.zeros((pad,) + x.shape[1:], x.dtype)]),
                                   (g_steps, frozen))
    solution_like = jax.eval_shape(lambda: run.step(run.initial_carry(state0, c0), jnp.array(0))[2])

    def rerun(c, k):  # a step again, keeping its start and converged solution
        nxt, _, solution = run.step(c, k)
        return nxt, (c[0], c[1], solution)

    rerun_step = _padded(run, rerun, lambda c, k: (c, (c[0], c[1], jnp.zeros(solution_like.shape,
                                                                            solution_like.dtype))))

    def step_bwd(c, xs):
        l_state, l_c, acc = c
        k, state, c_before, solution, fr, g_step = xs
        cb_dyn, cb_rest = inexact(c_before)

        def solved(d, s, cb):
            kept, c_kept, record, c_out = eqx.combine(d, run_static).solved_step(
                k, s, eqx.combine(cb, cb_rest), solution, fr)
            return kept, inexact(c_kept)[0], inexact(record)[0], inexact(c_out)[0]

        _, vjp = jax.vjp(solved, run_dyn, state, cb_dyn)
        d_run, d_state, d_c = vjp((l_state, l_c, *g_step))
        return (d_state, d_c, add_trees(acc, d_run)), None

    step_back = _padded(run, step_bwd, lambda c, xs: (c, None), step_of=lambda xs: xs[0])

    def block_bwd(carry, xs):
        i, start, g_block, frozen_block = xs
        ks = i * length + jnp.arange(length)
        _, (states, c_befores, solutions) = jax.lax.scan(rerun_step, start, ks)
        carry, _ = jax.lax.scan(step_back, carry,
                                (ks, states, c_befores, solutions, frozen_block, g_block), reverse=True)
        return carry, None

    carry = (or_zeros(g_end, state0), or_zeros(None if g_c_end is None else inexact(g_c_end)[0], inexact(c0)[0]),
             zeros_like_tree(run_dyn))
    blocked = jax.tree.map(lambda x: x.reshape((n_blocks, length) + x.shape[1:]), (g_steps, frozen))
    (l_state0, l_c0, acc), _ = jax.lax.scan(block_bwd, carry, (jnp.arange(n_blocks), starts, *blocked),
                                            reverse=True)
    return acc, l_state0, l_c0
