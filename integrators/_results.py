"""Outcome of an integration, carried out of ``jit`` as data (never as NaN)."""

import equinox as eqx
import jax
import jax.numpy as jnp


class RESULTS(eqx.Enumeration):
    """Why an integration stopped being trustworthy (``successful`` if it did not)."""

    successful = ""
    newton_not_converged = (
        "The Newton-Raphson iteration of an implicit step did not meet its "
        "tolerance within max_newton_iterations."
    )
    nonfinite_state = "The state became NaN or infinite."
    root_not_converged = "Newton's method for a nonlinear equation did not meet its tolerance within max_steps."
    root_stalled = "No step length along the Newton direction reduced the residual (damped Newton stalled)."


def where_results(pred, a: RESULTS, b: RESULTS) -> RESULTS:
    """Elementwise choice between two RESULTS items (one result per case; ``pred`` may be an array)."""
    return jax.tree.map(lambda x, y: jnp.where(pred, x, y), a, b)
