"""Reward terms of the writing task (paper Table B2, as stated in issue 5).

``r_pos = −log10(‖x_ext,xy − x_tg‖ + 3)``, ``r_height = −log10(|x_ext,z − z_plane| + 3)``,
``r_time = 0.5``, ``r_smooth = −0.01‖a_t − a_{t−1}‖``, ``r_con = 0.001·Σ f_int`` if all three
fingertips are in contact, ``−0.05`` if some but not all are, ``−0.5`` if none is, and
``r_ext = 0.08·(−|f_ext − f_th|)``.

The paper does not state the length unit inside the two logarithms. In metres those terms are
flat (slope 1/(3 ln 10) ≈ 0.145 per metre, i.e. 1e-4 per millimetre of error), so distances are
measured in ``length_unit`` metres, millimetres by default; ``length_unit=1.0`` reproduces the
literal formula in metres. Forces are in newtons.
"""

from __future__ import annotations

import numpy as np

TERMS = ("pos", "height", "time", "smooth", "con", "ext")


def reward_terms(
    x_ext: np.ndarray,
    x_tg: np.ndarray,
    z_plane: float,
    action: np.ndarray,
    prev_action: np.ndarray,
    f_int: np.ndarray,
    in_contact: np.ndarray,
    f_ext: np.ndarray,
    f_th: float = 0.5,
    length_unit: float = 1e-3,
) -> dict[str, np.ndarray]:
    """Every reward term for a batch.

    Args:
        x_ext: ``(E, 3)`` pen-tip contact position, m (simulator truth).
        x_tg: ``(E, 2)`` target on the plane, m.
        z_plane: Plane height, m.
        action: ``(E, A)`` current action; prev_action: ``(E, A)`` previous one.
        f_int: ``(E, 3)`` in-hand contact force magnitudes from the tactile pads, N.
        in_contact: ``(E, 3)`` whether each pad currently has an active taxel.
        f_ext: ``(E,)`` pen-tip normal force, N.
        f_th: Target tip force, N.
        length_unit: Metres per unit of the distances in ``r_pos`` and ``r_height``.

    Returns:
        ``{name: (E,)}`` for the names in :data:`TERMS`.
    """
    e = x_ext.shape[0]
    d_xy = np.linalg.norm(x_ext[:, :2] - x_tg, axis=-1) / length_unit
    d_z = np.abs(x_ext[:, 2] - z_plane) / length_unit
    n_contact = in_contact.sum(axis=-1)
    con = np.where(n_contact == in_contact.shape[-1], 0.001 * f_int.sum(axis=-1), np.where(n_contact == 0, -0.5, -0.05))
    return {
        "pos": -np.log10(d_xy + 3.0),
        "height": -np.log10(d_z + 3.0),
        "time": np.full(e, 0.5),
        "smooth": -0.01 * np.linalg.norm(action - prev_action, axis=-1),
        "con": con,
        "ext": 0.08 * -np.abs(f_ext - f_th),
    }


def total_reward(terms: dict[str, np.ndarray]) -> np.ndarray:
    """Sum of the terms, ``(E,)``."""
    return sum(terms[name] for name in TERMS)
