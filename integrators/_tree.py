"""Pytree helpers shared by the solvers and the adjoints."""

import equinox as eqx
import jax
import jax.numpy as jnp


def stop_array_gradients(tree):
    """``stop_gradient`` on the array leaves only: python-number settings stay python numbers (static to jit)."""
    return jax.tree.map(lambda x: jax.lax.stop_gradient(x) if eqx.is_array(x) else x, tree)


def float_arrays(tree):
    # Python floats become arrays: a custom VJP hands a traced float back as a Python scalar,
    # which a closure-converted function would take for a static argument.
    return jax.tree.map(lambda x: jnp.asarray(x) if isinstance(x, float) else x, tree)


def any_leaf(tree) -> bool:
    """Whether any leaf is true (of a custom VJP's ``perturbed`` flags: is anything differentiated)."""
    return any(jax.tree.leaves(tree))


def sum_to(x, shape):
    """Sum the broadcast axes of x away so it has ``shape`` (the cotangent of a broadcast)."""
    lead = x.ndim - len(shape)
    x = jnp.sum(x, axis=tuple(range(lead))) if lead else x
    axes = tuple(i for i, (a, b) in enumerate(zip(x.shape, shape)) if b == 1 and a != 1)
    return jnp.sum(x, axis=axes, keepdims=True) if axes else x


def zeros_like_tree(tree):
    return jax.tree.map(jnp.zeros_like, tree)


def add_trees(a, b):
    return jax.tree.map(jnp.add, a, b)


def inexact(tree):
    """(floating-point arrays, the rest) of a pytree: what carries cotangents and what does not."""
    return eqx.partition(tree, eqx.is_inexact_array)


def or_zeros(cotangent, like):
    """A cotangent with its symbolic zeros (None) made zero arrays shaped as ``like`` (arrays or shapes)."""
    zeros = lambda x: jnp.zeros(x.shape, x.dtype)  # noqa: E731
    if cotangent is None:
        return jax.tree.map(zeros, like)
    return jax.tree.map(lambda x, c: zeros(x) if c is None else c, like, cotangent)
