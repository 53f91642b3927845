"""integrators: time stepping of modal (diagonal second-order) systems.

Pure numerics: knows modes, loads and state-dependent forces, nothing about
structures.  The linear part of every mode is propagated exactly (transition
matrix, seed eqs. 25-29), so stiff high modes cost no step-size restriction.

* :class:`CacciolaMuscolino`: the papers' transition-matrix scheme with
  Newton-Raphson on the implicit nonlinear part (order 2; exact for linear
  systems under piecewise-linear loads).
* :class:`ETDRK4`: fourth-order exponential Runge-Kutta on the same closed forms.
* :class:`AbstractStateTerm`: forces of q' and internal states z with their own rates
  (hysteresis, lag states, added mass), stepped through :func:`integrate` by :class:`ETDRK4` or
  :class:`CacciolaMuscolino` (the coupled step below, z the rates of auxiliary coordinates).
* :func:`integrate_partitioned`: first-order states (a rigid body in flight) and modes sharing a
  load (:class:`AbstractPartitionedTerm`) under a discrete controller (:class:`AbstractController`)
  that may freeze the run on an event; :class:`PartitionedCacciolaMuscolino` (RK4 and the
  transition-matrix step coupled by Newton on the modes' end state) or :class:`PartitionedETDRK4`
  (explicit, order 4), differentiated by :class:`CheckpointAdjoint` or :class:`DiscreteAdjoint`.
* :func:`integrate_coupled`: modes coupled to rigid coordinates (a dropped mass, a strut) through
  shared forces and inertia, any term of :class:`AbstractCoupledTerm`; the same scheme, Newton on
  the step's accelerations and modal load (:class:`CoupledCacciolaMuscolino`), or explicit, order 4
  (:class:`CoupledETDRK4`: the term's equations solved at each stage); both adjoints.

Importing changes no setting: call :func:`configure` once, before the first
computation, for float64 and one CPU device per core.  Float32 arrays give a
float32 run.  Internal helpers live in the private modules (``integrators._linalg``,
``integrators._transition``, ...) and may change without notice.
"""

from ._adjoint import AbstractAdjoint as AbstractAdjoint
from ._adjoint import CheckpointAdjoint as CheckpointAdjoint
from ._adjoint import DiscreteAdjoint as DiscreteAdjoint
from ._config import DeviceConfigurationWarning as DeviceConfigurationWarning
from ._config import Float64DisabledWarning as Float64DisabledWarning
from ._config import configure as configure
from ._coupled import AbstractCoupledCoefficients as AbstractCoupledCoefficients
from ._coupled import AbstractCoupledSolver as AbstractCoupledSolver
from ._coupled import AbstractCoupledTerm as AbstractCoupledTerm
from ._coupled import CoupledCacciolaMuscolino as CoupledCacciolaMuscolino
from ._coupled import CoupledFlags as CoupledFlags
from ._coupled import CoupledStageCoefficients as CoupledStageCoefficients
from ._coupled import CoupledState as CoupledState
from ._coupled import CoupledStepCoefficients as CoupledStepCoefficients
from ._coupled import consistent_state as consistent_state
from ._coupled import integrate_coupled as integrate_coupled
from ._coupled_explicit import CoupledETDRK4 as CoupledETDRK4
from ._integrate import integrate as integrate
from ._parallel import shard_cases as shard_cases
from ._parallel import sharded_vmap as sharded_vmap
from ._partitioned import AbstractController as AbstractController
from ._partitioned import AbstractPartitionedSolver as AbstractPartitionedSolver
from ._partitioned import AbstractPartitionedTerm as AbstractPartitionedTerm
from ._partitioned import ConstantController as ConstantController
from ._partitioned import PartitionedCacciolaMuscolino as PartitionedCacciolaMuscolino
from ._partitioned import PartitionedCoefficients as PartitionedCoefficients
from ._partitioned import PartitionedETDRK4 as PartitionedETDRK4
from ._partitioned import PartitionedSolution as PartitionedSolution
from ._partitioned import PartitionedState as PartitionedState
from ._partitioned import PartitionedStep as PartitionedStep
from ._partitioned import integrate_partitioned as integrate_partitioned
from ._partitioned import partitioned_state as partitioned_state
from ._results import RESULTS as RESULTS
from ._root import RootSolution as RootSolution
from ._root import newton_root as newton_root
from ._solution import Solution as Solution
from ._solver import ETDRK4 as ETDRK4
from ._solver import AbstractImplicitSolver as AbstractImplicitSolver
from ._solver import AbstractModalSolver as AbstractModalSolver
from ._solver import CacciolaMuscolino as CacciolaMuscolino
from ._solver import StepStats as StepStats
from ._term import AbstractModalTerm as AbstractModalTerm
from ._term import AbstractStateTerm as AbstractStateTerm
from ._term import LinearModalTerm as LinearModalTerm
from ._term import ModalTerm as ModalTerm
from ._term import StateTerm as StateTerm
from ._transition import forcing_columns as forcing_columns
from ._transition import system_matrix as system_matrix
from ._transition import transition_matrix as transition_matrix

SOLVERS = {CacciolaMuscolino.name: CacciolaMuscolino, ETDRK4.name: ETDRK4}
"""The solvers by their command-line name (``"cacciola-muscolino"``, ``"etdrk4"``)."""

# The public names (what the API reference documents).
__all__ = [
    "AbstractAdjoint",
    "AbstractController",
    "AbstractCoupledCoefficients",
    "AbstractCoupledSolver",
    "AbstractCoupledTerm",
    "AbstractImplicitSolver",
    "AbstractModalSolver",
    "AbstractModalTerm",
    "AbstractPartitionedSolver",
    "AbstractPartitionedTerm",
    "AbstractStateTerm",
    "CacciolaMuscolino",
    "CheckpointAdjoint",
    "configure",
    "ConstantController",
    "consistent_state",
    "CoupledCacciolaMuscolino",
    "CoupledETDRK4",
    "CoupledFlags",
    "CoupledState",
    "CoupledStageCoefficients",
    "CoupledStepCoefficients",
    "DeviceConfigurationWarning",
    "DiscreteAdjoint",
    "ETDRK4",
    "Float64DisabledWarning",
    "forcing_columns",
    "integrate",
    "integrate_coupled",
    "integrate_partitioned",
    "LinearModalTerm",
    "ModalTerm",
    "newton_root",
    "PartitionedCacciolaMuscolino",
    "PartitionedCoefficients",
    "PartitionedETDRK4",
    "PartitionedSolution",
    "PartitionedState",
    "PartitionedStep",
    "partitioned_state",
    "RESULTS",
    "RootSolution",
    "shard_cases",
    "sharded_vmap",
    "Solution",
    "StateTerm",
    "StepStats",
    "system_matrix",
    "transition_matrix",
]
