from ._base import AbstractModalSolver, StepStats
from ._cacciola_muscolino import CacciolaMuscolino
from ._etdrk4 import ETDRK4

__all__ = ["AbstractModalSolver", "StepStats", "CacciolaMuscolino", "ETDRK4"]
