"""Synthetic inputs for ``softact writing calibrate`` and ``sysid`` (to try them without a real hand).

:func:`write_synthetic_data` writes, into one folder:

- ``calibration.csv``: 8 taxels, each 45 (voltage, force) points on the curve of
  :func:`~softact.rigid.writing.calibration.synthetic_calibration_data` with random ``a, b, c``
  and 2 outliers;
- ``joints.npz``: a 400-sample (5 ms) excitation of the 6 joints with the gains of Table C2
  (:class:`~softact.rigid.writing.hand.HandConfig`), measured with 1 mrad noise;
- ``synth_config.json``: the seed and the true parameters (taxel curves, gains), so a fit can be
  checked against them.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np

from softact.fileio import atomic_path, save_npz_atomic, write_json_atomic

NUM_TAXELS = 8
"""Taxels in the synthetic calibration CSV."""
POINTS_PER_TAXEL = 45
"""Calibration points per taxel (2 of them outliers)."""
JOINT_DT = 0.005
"""Sample interval of the joint recording, s."""
JOINT_SAMPLES = 400
"""Samples of the joint recording."""
JOINT_NOISE = 1.0e-3
"""Standard deviation of the measured joint angles' noise, rad."""


def write_synthetic_data(out: str | os.PathLike[str], seed: int = 0) -> dict[str, Any]:
    """Write the synthetic calibration CSV, joint recording and their true parameters to ``out``.

    Args:
        out: Output folder (created).
        seed: Seed of every random draw.

    Returns:
        The contents of ``synth_config.json``.
    """
    from softact.rigid.writing.calibration import synthetic_calibration_data
    from softact.rigid.writing.hand import HandConfig
    from softact.rigid.writing.joints import simulate_joint
    from softact.rigid.writing.sysid import JOINT_NAMES, SysIdConfig, excitation_targets

    rng = np.random.default_rng(seed)
    folder = Path(out)
    folder.mkdir(parents=True, exist_ok=True)
    lines = ["taxel,voltage,force"]
    taxels = []
    for tid in range(NUM_TAXELS):
        a, b, c = rng.uniform(0.08, 0.2), rng.uniform(0.85, 1.1), rng.uniform(0.05, 0.18)
        v, f = synthetic_calibration_data(rng, a, b, c, n=POINTS_PER_TAXEL, outliers=2)
        lines += [f"{tid},{int(vi)},{fi:.5f}" for vi, fi in zip(v, f)]
        taxels.append({"taxel": tid, "a": float(a), "b": float(b), "c": float(c)})
    with atomic_path(folder / "calibration.csv") as tmp:
        tmp.write_text("\n".join(lines) + "\n", encoding="utf-8")
    hand, sc = HandConfig(), SysIdConfig()
    n_joints = len(JOINT_NAMES)
    targets = excitation_targets(rng, JOINT_SAMPLES, n_joints, JOINT_DT)
    meas = np.stack([simulate_joint(targets[:, j], 0.0, np.array([hand.kp[j]]), np.array([hand.kd[j]]), sc.joint_inertia,
                                    JOINT_DT, sc.substeps)[:, 0] for j in range(n_joints)], 1)
    meas += rng.normal(0, JOINT_NOISE, meas.shape)
    save_npz_atomic(folder / "joints.npz", {"t": JOINT_DT * np.arange(JOINT_SAMPLES), "target": targets, "measured": meas,
                                            "joint_names": np.array(JOINT_NAMES)})
    record = {"command": "writing synth-data", "seed": seed, "taxels": taxels, "points_per_taxel": POINTS_PER_TAXEL,
              "outliers_per_taxel": 2,
              "joints": {name: {"kp": float(hand.kp[j]), "kd": float(hand.kd[j])} for j, name in enumerate(JOINT_NAMES)},
              "joint_dt": JOINT_DT, "joint_samples": JOINT_SAMPLES, "joint_noise": JOINT_NOISE,
              "joint_inertia": sc.joint_inertia, "substeps": sc.substeps}
    write_json_atomic(folder / "synth_config.json", record)
    return record
