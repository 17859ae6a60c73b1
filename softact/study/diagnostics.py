"""Diagnostics of the study report: the pad's Cartesian stiffness and the torque-limit sensitivity check."""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from softact.study.pipeline import Pipeline


def finger_stiffness(pipe: Pipeline) -> tuple[float, float]:
    """Range of the two soft Cartesian stiffnesses of a spine finger's pad, straight and curled by 90°, N/m (from J K⁻¹ Jᵀ)."""
    from softact.hands.spine import QuasiStaticSpineHand
    from softact.study.contact import pad_hand

    hand = QuasiStaticSpineHand(pipe.cfg.retarget.hand)
    centre = pad_hand(hand, pipe.cfg.contact.tip_radius)
    curled = hand.rest_actuation()
    # A 90° curl spread evenly over the joints (independent of the torque limit, which may allow far more).
    curled[:, 0::2] = hand.config.joint_stiffness * (np.pi / 2) / (hand.config.num_capsules - 1)
    k = hand.config.joint_stiffness
    stiff = []
    for act in (hand.rest_actuation(), curled):
        _, jac = centre.fingertip_positions_and_jacobian(act)
        eig = np.sort(np.linalg.eigvalsh(k * jac[0] @ jac[0].T))[-2:]  # the two soft directions
        stiff += [1 / eig[0], 1 / eig[1]]
    return float(min(stiff)), float(max(stiff))


TORQUE_SCALES = (0.1, 1.0, 2.0)
"""Multiples of the hand's torque limit in the report's grip-force sensitivity check."""
SENSITIVITY_METHODS = ("softact", "softact_force", "kinematic")
"""Methods of that check (those of the run among them)."""


def torque_limit_sensitivity(pipe: Pipeline) -> list[dict[str, Any]]:
    """Open-loop success on the nominal hand (seed 0) when the torque limit is scaled (a diagnostic, not the study).

    Every demo is retargeted with each method of :data:`SENSITIVITY_METHODS` in the run on the
    hand of the run's config with ``torque_limit`` × each of :data:`TORQUE_SCALES`, and judged by
    the same contact model. It shows how much of the missing task success is the hand's actuation
    limit rather than the contact geometry.

    Returns:
        Rows ``{scale, torque_limit, method, task, success, hold_fraction, geometric_hold_fraction, normal_force_median}``.
    """
    from softact.hands.spine import QuasiStaticSpineHand
    from softact.study.contact import fingertip_contacts
    from softact.study.hold import evaluate_grasp
    from softact.study.methods import run_method

    base = pipe.retarget_config(0)
    rows = []
    for scale in TORQUE_SCALES:
        hand_cfg = dataclasses.replace(base.hand, torque_limit=base.hand.torque_limit * scale)
        rcfg = dataclasses.replace(base, hand=hand_cfg)
        hand = QuasiStaticSpineHand(hand_cfg)
        for m in (m for m in SENSITIVITY_METHODS if m in pipe.cfg.methods):
            for d in pipe.inputs:
                res = run_method(m, d.demo, hand, rcfg)
                g = evaluate_grasp(fingertip_contacts(hand, res.actuation, res.ee_pose, d.scene, pipe.cfg.contact), d.scene, pipe.cfg.contact)
                rows.append({"scale": scale, "torque_limit": hand_cfg.torque_limit, "method": m, "task": d.demo.task,
                             "success": bool(g["success"]), "hold_fraction": g["hold_fraction"],
                             "geometric_hold_fraction": g["geometric_hold_fraction"], "normal_force_median": g["normal_force_median"]})
    return rows


def table_sensitivity(rows: Sequence[dict[str, Any]]) -> list[str]:
    lines = ["| torque limit (N·m) | method | " + " | ".join(dict.fromkeys(r["task"] for r in rows)) + " |"]
    tasks = list(dict.fromkeys(r["task"] for r in rows))
    lines.append("|---|---|" + "---|" * len(tasks))
    for scale in dict.fromkeys(r["scale"] for r in rows):
        for m in dict.fromkeys(r["method"] for r in rows):
            sel = {r["task"]: r for r in rows if r["scale"] == scale and r["method"] == m}
            if not sel:
                continue
            cells = [f"{'**success**' if sel[t]['success'] else 'fail'}: held {sel[t]['hold_fraction']:.2f}, geometric "
                     f"{sel[t]['geometric_hold_fraction']:.2f}, {sel[t]['normal_force_median']:.2f} N" for t in tasks]
            lines.append(f"| {next(iter(sel.values()))['torque_limit']:g} | {m} | " + " | ".join(cells) + " |")
    return lines
