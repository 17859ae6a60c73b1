"""Load-balanced allocation of robot fingers to human fingers (paper Appendix C-D).

Problem: given per-finger loads ``F_r ≥ 0`` (r = 0..4) and ``N_f`` robot fingers, choose integers
``n_r ≥ 0`` with ``Σ n_r = N_f`` minimising ``max_r F_r / n_r``.

Conventions (documented in ``docs/retargeting.md``):
- A finger with zero load contributes nothing to the objective (``0 / n = 0``, including
  ``n = 0``): it needs no robot finger.
- A loaded finger with ``n_r = 0`` contributes ``+∞``. When ``N_f`` is smaller than the number of
  loaded fingers every allocation is infinite; then the ``N_f`` most loaded fingers get one robot
  finger each (this minimises the largest unserved load).
- With no load at all (no contacts), every finger counts as load 1.
- Ties go to the lower finger index (thumb first).

The greedy rule "give the next robot finger to the finger with the largest ``F_r / n_r``"
(Jefferson/D'Hondt apportionment) is exact for this min-max objective: each step lowers the
current maximum as much as any single assignment can, and the exchange argument shows no
allocation with the same total has a smaller maximum. ``tests/retarget/test_allocation.py``
checks it against brute force.
"""

from __future__ import annotations

import numpy as np

from softact.errors import InputError


def allocate_fingers(loads: np.ndarray, num_fingers: int) -> np.ndarray:
    """Integer allocation ``n_r`` minimising ``max_r F_r / n_r`` with ``Σ n_r = num_fingers``.

    Args:
        loads: ``(R,)`` non-negative loads (any consistent unit; N·(frames) from Stage 1).
        num_fingers: Robot fingers to distribute, ``N_f ≥ 1``.

    Returns:
        ``(R,)`` int allocation.

    Raises:
        InputError: Loads that are not finite and non-negative, or ``num_fingers < 1``.
    """
    f = np.asarray(loads, dtype=float)
    if f.ndim != 1 or np.any(~np.isfinite(f)) or np.any(f < 0):
        raise InputError(f"loads: expected a 1-D array of finite non-negative values, got {loads!r}")
    if num_fingers < 1:
        raise InputError(f"num_fingers: the hand must have >= 1 robot finger, got {num_fingers}")
    if not np.any(f > 0):
        f = np.ones_like(f)
    n = np.zeros(f.shape[0], dtype=np.int64)
    for _ in range(num_fingers):
        unserved = (n == 0) & (f > 0)
        if np.any(unserved):
            # Largest unserved load first; argmax returns the lowest index on ties.
            r = int(np.argmax(np.where(unserved, f, -1.0)))
        else:
            r = int(np.argmax(f / np.maximum(n, 1)))
        n[r] += 1
    return n


def max_share(loads: np.ndarray, allocation: np.ndarray) -> float:
    """Objective ``max_r F_r / n_r`` with the module's conventions (0 for unloaded, ∞ unserved)."""
    f = np.asarray(loads, dtype=float)
    n = np.asarray(allocation)
    share = np.where(f > 0, np.divide(f, n, out=np.full_like(f, np.inf), where=n > 0), 0.0)
    return float(share.max()) if share.size else 0.0
