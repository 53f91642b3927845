"""Pytree helpers shared by the solvers."""

import equinox as eqx
import jax


def stop_array_gradients(tree):
    """``stop_gradient`` on the array leaves only: python-number settings stay python numbers (static to jit)."""
    return jax.tree.map(lambda x: jax.lax.stop_gradient(x) if eqx.is_array(x) else x, tree)
