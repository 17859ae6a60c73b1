"""softact: force-aware retargeting of human demonstrations to soft robotic hands.

The top-level package imports nothing heavy; import the submodules you need
(``softact.demo``, ``softact.retarget``, ``softact.hands`` ...).
"""

__version__ = "0.1.0"

__all__ = ["__version__"]
