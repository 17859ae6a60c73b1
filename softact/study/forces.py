"""Contact-force error of a robot trajectory against the demonstration (issue 7).

Definitions (world frame, forces on the hand, N):

- **Demo force of robot finger i** at frame ``t``: the sum of the demonstration's contact forces
  at frame ``t`` whose hand vertex belongs to the human finger ``π(i)`` it tracks
  (``finger_mapping``), divided by the number of robot fingers that share ``π(i)``
  (:func:`softact.retarget.finger_forces.demo_finger_forces`, the force Stage 2 feeds forward).
  Contacts on the palm or on human fingers no robot finger tracks are not attributed.
- **Model force of robot finger i**: the normal contact force of the quasi-static pad model,
  ``N_i n_i`` (:class:`softact.study.contact.FingertipContacts`), zero without contact.
- **Frames**: every frame up to the end of the hold phase where either force is non-zero on any
  robot finger.
- **Error**: ``rmse = sqrt(mean over frames and fingers ‖F_model − F_demo‖²)`` (N), its magnitude
  part ``rmse_magnitude`` (same with ‖F_model‖ − ‖F_demo‖), and ``relative = rmse / sqrt(mean
  ‖F_demo‖²)`` (1 = as large as the demonstrated forces; a hand that touches nothing scores 1).
"""

from __future__ import annotations

import numpy as np

from softact.errors import InputError
from softact.retarget.finger_forces import contact_fingers, demo_finger_forces

__all__ = ["contact_fingers", "demo_finger_forces", "force_error"]


def force_error(model: np.ndarray, demo: np.ndarray, end_frame: int) -> dict[str, float]:
    """Force error between model and demo finger forces ``(T, N_f, 3)`` (module docstring).

    Returns:
        ``rmse`` (N), ``rmse_magnitude`` (N), ``relative`` and ``frames`` (frames compared).
    """
    if model.shape != demo.shape:
        raise InputError(f"force_error: model forces {model.shape} and demo forces {demo.shape} differ in shape")
    t = np.arange(model.shape[0]) <= end_frame
    any_force = (np.linalg.norm(model, axis=-1) > 0).any(axis=1) | (np.linalg.norm(demo, axis=-1) > 0).any(axis=1)
    sel = t & any_force
    if not sel.any():
        return {"rmse": 0.0, "rmse_magnitude": 0.0, "relative": 0.0, "frames": 0}
    m, d = model[sel], demo[sel]
    err = float(np.sqrt(np.mean(np.sum((m - d) ** 2, axis=-1))))
    mag = float(np.sqrt(np.mean((np.linalg.norm(m, axis=-1) - np.linalg.norm(d, axis=-1)) ** 2)))
    scale = float(np.sqrt(np.mean(np.sum(d**2, axis=-1))))
    return {"rmse": err, "rmse_magnitude": mag, "relative": err / scale if scale > 0 else float("inf"), "frames": int(sel.sum())}
