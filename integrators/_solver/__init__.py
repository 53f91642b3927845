from ._base import AbstractImplicitSolver, AbstractModalSolver, StepStats
from ._cacciola_muscolino import CacciolaMuscolino
from ._etdrk4 import ETDRK4

__all__ = ["AbstractImplicitSolver", "AbstractModalSolver", "StepStats", "CacciolaMuscolino", "ETDRK4"]
