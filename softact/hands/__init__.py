"""Robot soft hands behind one interface, :class:`SoftHandModel`.

Implementations: :class:`QuasiStaticSpineHand` (this package, analytic, fast) and the Newton FEM
simulator in :mod:`softact.sim`.
"""

from softact.hands.base import SoftHandModel
from softact.hands.spine import QuasiStaticSpineHand, SpineHandConfig

__all__ = ["QuasiStaticSpineHand", "SoftHandModel", "SpineHandConfig"]
