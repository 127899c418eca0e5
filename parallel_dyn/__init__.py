"""parallel_dyn: kinematics and dynamics of parallel (closed-loop) robots on Pinocchio."""
from .errors import ParallelDynError

__version__ = "0.1.0"
__all__ = ["ParallelDynError", "__version__"]
