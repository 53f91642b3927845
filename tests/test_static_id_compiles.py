"""solve_static compiles once per model size and load bucket, and its padding changes no number.

The static-identification stage solves equilibria of many ROMs that differ only in metadata (a static
field of ModalROM), in a missing quadratic/cubic block, or in the number of loads; each used to compile
the vmapped Newton solve again (issue 24 point 1)."""

import logging

import jax
import numpy as np
from _static_id_truth import load_cases, true_rom

import identification
import rom


def _solver_compiles(fn, caplog):
    """(fn(), number of compilations of the jitted equilibrium solve and residual) from JAX's compile log."""
    caplog.clear()
    with jax.log_compiles(True), caplog.at_level(logging.WARNING):
        out = fn()
    names = ("_equilibria", "_relative_residual")  # name prefixes (jit(_equilibria_arrays), ...)
    return out, sum(1 for r in caplog.records if r.getMessage().startswith("Compiling")
                    and any(f"jit({n}" in r.getMessage() for n in names))


def test_padded_solve_matches_the_traced_unpadded_solve():
    # the jitted call traces the loads: no padding there, so this compares against the plain vmapped solve
    model, _ = true_rom()
    forces = load_cases(n=3)  # 18 loads, padded to 128 outside a trace
    q, info = identification.solve_static(model, forces, return_info=True)
    q_ref, info_ref = jax.jit(lambda f: identification.solve_static(model, f, throw=False, return_info=True))(forces)
    assert q.shape == (18, 2) and info["converged"].shape == (18,)
    np.testing.assert_allclose(np.asarray(q), np.asarray(q_ref), rtol=1e-13, atol=0)
    np.testing.assert_allclose(np.asarray(info["residual"]), np.asarray(info_ref["residual"]), rtol=1e-6, atol=1e-16)
    assert np.all(np.asarray(info["iterations"]) == np.asarray(info_ref["iterations"]))
    # and each load solved on its own (a different bucket lane) gives the same equilibrium
    for i in (0, 7, 17):
        np.testing.assert_allclose(np.asarray(identification.solve_static(model, forces[i])), np.asarray(q[i]),
                                   rtol=1e-12, atol=1e-15)


def test_models_differing_in_meta_none_blocks_or_load_count_share_one_compilation(caplog):
    model, (a, b) = true_rom()
    # every model from host arrays: the compile count must not depend on what earlier tests in this process did to
    # the (cached) truth model's arrays (device-committed or not, weakly typed or not)
    a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
    model = rom.ModalROM(*(np.asarray(x, np.float64) for x in (model.omega, model.zeta, model.phi)), model.dofs, a, b)
    forces = np.asarray(load_cases(n=3), np.float64)
    _, n_first = _solver_compiles(lambda: identification.solve_static(model, forces), caplog)
    assert n_first in (0, 2)  # the solve and the residual, unless an earlier test compiled this size
    other_meta = model.with_meta(label="same arrays, other metadata")
    quadratic_only = rom.ModalROM(model.omega, model.zeta, model.phi, model.dofs, np.asarray(a), None)
    cubic_only = rom.ModalROM(model.omega, model.zeta, model.phi, model.dofs, None, 0.5 * np.asarray(b))

    calls = {"other metadata": lambda: identification.solve_static(other_meta, forces[:11]),
             "no cubic block": lambda: identification.solve_static(quadratic_only, 0.3 * forces, throw=False),
             "no quadratic block": lambda: identification.solve_static(cubic_only, 0.3 * forces[5:], throw=False)}
    counted = {name: _solver_compiles(fn, caplog) for name, fn in calls.items()}
    recompiled = {name: n for name, (_, n) in counted.items() if n}
    assert not recompiled, f"compilations of the solve for models of the same size and load bucket: {recompiled}"
    q_meta, q_a, q_b = (q for q, _ in counted.values())
    q_full = identification.solve_static(model, forces[:11])
    np.testing.assert_array_equal(np.asarray(q_meta), np.asarray(q_full))
    # a None block solves as zeros: each equilibrium holds its load with the model's own force law
    for m, f, q in ((quadratic_only, 0.3 * forces, q_a), (cubic_only, 0.3 * forces[5:], q_b)):
        p = f @ np.asarray(model.phi)
        r = np.asarray(jax.vmap(m.static_force)(q)) - p
        assert np.max(np.abs(r)) <= 1e-8 * np.max(np.abs(p))
