"""Newton/Warp soft-hand simulator: Neo-Hookean tet fingers on capsule spines (issue 3).

Heavy imports (warp, newton) happen only when a simulator is built, so importing the configs and
meshes is cheap.
"""

from softact.sim.config import FingerConfig, HandSimConfig, MaterialConfig, ObjectConfig, SolverConfig

__all__ = ["FingerConfig", "HandSimConfig", "MaterialConfig", "ObjectConfig", "SolverConfig"]
