"""integrators: time stepping of modal (diagonal second-order) systems.

Pure numerics: knows modes, loads and state-dependent forces, nothing about
structures.  The linear part of every mode is propagated exactly (transition
matrix, seed eqs. 25-29), so stiff high modes cost no step-size restriction.

* :class:`CacciolaMuscolino`: the papers' transition-matrix scheme with
  Newton-Raphson on the implicit nonlinear part (order 2; exact for linear
  systems under piecewise-linear loads).
* :class:`ETDRK4`: fourth-order exponential Runge-Kutta on the same closed forms.

Float64 is enabled on import (``jax_enable_x64``); pass float32 arrays for a
float32 run.  See :mod:`integrators._host` for the host-device default.
"""

from ._host import configure_host_devices as _configure_host_devices

_configure_host_devices()

import jax as _jax  # noqa: E402

_jax.config.update("jax_enable_x64", True)

from ._adjoint import AbstractAdjoint, CheckpointAdjoint, DiscreteAdjoint  # noqa: E402
from ._host import host_device_count_hint  # noqa: E402
from ._integrate import integrate  # noqa: E402
from ._linalg import materialize, solve_small  # noqa: E402
from ._parallel import in_chunks, shard_batch, shard_cases, sharded_vmap  # noqa: E402
from ._results import RESULTS, where_results  # noqa: E402
from ._solution import Solution  # noqa: E402
from ._solver import AbstractModalSolver, CacciolaMuscolino, ETDRK4, StepStats  # noqa: E402
from ._term import AbstractModalTerm, LinearModalTerm, ModalTerm  # noqa: E402
from ._transition import forcing_columns, gamma_matrices_eq26, system_matrix, transition_matrix  # noqa: E402

SOLVERS = {CacciolaMuscolino.name: CacciolaMuscolino, ETDRK4.name: ETDRK4}

__all__ = [
    "AbstractAdjoint",
    "CheckpointAdjoint",
    "DiscreteAdjoint",
    "AbstractModalSolver",
    "AbstractModalTerm",
    "CacciolaMuscolino",
    "ETDRK4",
    "LinearModalTerm",
    "ModalTerm",
    "RESULTS",
    "where_results",
    "SOLVERS",
    "Solution",
    "StepStats",
    "forcing_columns",
    "gamma_matrices_eq26",
    "host_device_count_hint",
    "integrate",
    "shard_batch",
    "in_chunks",
    "shard_cases",
    "materialize",
    "solve_small",
    "sharded_vmap",
    "system_matrix",
    "transition_matrix",
]
