"""Fingertip tactile sensing: summed pressure ``s_j`` and contact normal ``φ_j`` (Sauser et al. §4.1).

Each fingertip carries ``N_tax`` taxels (12 on the iCub); taxel ``i`` has a unit normal ``r_i`` to
the fingertip surface, expressed in the fingertip frame (x = palmar direction, z = along the distal
phalanx). From taxel pressures ``p_ji``:

* ``s_j = Σ_i p_ji`` (sensor units),
* ``r*_j = Σ_i p_ji r_i`` and ``φ_j = r*_j / ‖r*_j‖`` (unit, fingertip frame).

A fingertip whose weighted sum vanishes (no pressure at all) gets ``φ_j = 0``; its reliability
(Eq. 3) is then 0 and the model ignores it.
"""

from __future__ import annotations

import numpy as np

from softact.errors import InputError


def taxel_normals(
    num_taxels: int = 12, cap_half_angle: float = np.deg2rad(70.0), cap_tilt: float = np.deg2rad(60.0)
) -> np.ndarray:
    """Unit normals of a fingertip's taxels, spread over a spherical cap of the fingertip.

    Taxels are placed on a Fibonacci spiral over a cap of half angle ``cap_half_angle`` whose axis
    lies in the fingertip's x–z plane, tilted by ``cap_tilt`` from the palmar axis x toward the tip
    axis z (the pad wraps the palmar side and the end of the fingertip, like the iCub's).

    Args:
        num_taxels: Taxels per fingertip.
        cap_half_angle: Half opening angle of the covered cap, rad.
        cap_tilt: Tilt of the cap axis from palmar (x) toward distal (z), rad.

    Returns:
        ``(num_taxels, 3)`` unit vectors in the fingertip frame.
    """
    if num_taxels < 3:
        raise InputError(f"taxel_normals: num_taxels must be >= 3 to estimate a 3-D normal, got {num_taxels}")
    i = np.arange(num_taxels) + 0.5
    cos_min = np.cos(cap_half_angle)
    cos_t = 1.0 - (1.0 - cos_min) * i / num_taxels
    sin_t = np.sqrt(1.0 - cos_t**2)
    az = np.pi * (3.0 - np.sqrt(5.0)) * i
    local = np.stack([cos_t, sin_t * np.cos(az), sin_t * np.sin(az)], axis=-1)  # cap axis along +x
    c, s = np.cos(cap_tilt), np.sin(cap_tilt)
    rot = np.array([[c, 0.0, -s], [0.0, 1.0, 0.0], [s, 0.0, c]])  # turns +x toward +z by cap_tilt
    return local @ rot.T


def contact_signature(pressures: np.ndarray, normals: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Summed pressure and pressure-weighted normal per fingertip.

    Args:
        pressures: ``(..., N_f, N_tax)`` taxel responses ``p_ji`` (sensor units, >= 0).
        normals: ``(N_tax, 3)`` or ``(N_f, N_tax, 3)`` taxel unit normals ``r_i``.

    Returns:
        ``(s, φ)``: ``(..., N_f)`` and ``(..., 3 N_f)`` (φ_j stacked finger by finger).

    Raises:
        InputError: Mismatched taxel counts.
    """
    p = np.asarray(pressures, dtype=float)
    r = np.asarray(normals, dtype=float)
    if p.ndim < 2 or r.shape[-1] != 3 or r.shape[-2] != p.shape[-1]:
        raise InputError(f"contact_signature: pressures (..., N_f, N_tax) and normals (N_tax, 3) disagree: {p.shape} vs {r.shape}")
    s = p.sum(axis=-1)
    rstar = np.einsum("...ji,...jik->...jk", p, np.broadcast_to(r, p.shape[-2:] + (3,)))
    norm = np.linalg.norm(rstar, axis=-1, keepdims=True)
    phi = np.where(norm > 1e-12, rstar / np.where(norm > 1e-12, norm, 1.0), 0.0)
    return s, phi.reshape(*p.shape[:-2], 3 * p.shape[-2])
