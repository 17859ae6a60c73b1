"""The robot-side interface every retargeting and policy stage talks to.

Frames and units: everything is in the **end-effector (EE) frame**, metres and N·m. The EE frame
has its origin at the centre of the circular finger base, z pointing out of the flange (the
direction the straight fingers point), x toward finger 0.

Actuation of one finger is a vector of ``A = actuation_dim`` torques (N·m): two orthogonal
bending torques (about the finger's local x then y axis) on each spine joint except the fixed
base, ordered joint by joint from the base: ``[τx_1, τy_1, τx_2, τy_2, ...]``.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np


@runtime_checkable
class SoftHandModel(Protocol):
    """Fingertip kinematics of a soft multi-finger hand as a function of actuation.

    Shapes: ``N_f`` fingers, ``A`` actuation values per finger. Batched methods accept any
    leading batch shape ``(...)``.
    """

    @property
    def num_fingers(self) -> int:
        """Number of robot fingers ``N_f``."""
        ...

    @property
    def actuation_dim(self) -> int:
        """Actuation values per finger ``A``."""
        ...

    @property
    def base_positions(self) -> np.ndarray:
        """Finger base centres in the EE frame, shape ``(N_f, 3)``, m."""
        ...

    def actuation_limits(self) -> tuple[np.ndarray, np.ndarray]:
        """Lower and upper actuation bounds, each of shape ``(N_f, A)``, N·m."""
        ...

    def rest_actuation(self) -> np.ndarray:
        """Actuation of the relaxed hand, shape ``(N_f, A)``, N·m (zeros for a passive spine)."""
        ...

    def fingertip_positions(self, actuation: np.ndarray) -> np.ndarray:
        """Fingertip positions at static equilibrium.

        Args:
            actuation: Shape ``(..., N_f, A)``, N·m.

        Returns:
            Shape ``(..., N_f, 3)``, m, EE frame.
        """
        ...

    def fingertip_jacobian(self, actuation: np.ndarray) -> np.ndarray:
        """Jacobian of each fingertip position w.r.t. its own finger's actuation.

        Args:
            actuation: Shape ``(N_f, A)``, N·m.

        Returns:
            Shape ``(N_f, 3, A)``, m/(N·m).
        """
        ...

    def sample_workspace(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """Fingertip positions for ``n`` actuations drawn uniformly within the limits.

        Returns:
            Shape ``(N_f, n, 3)``, m, EE frame.
        """
        ...
