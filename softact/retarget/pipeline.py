"""Algorithm 1: force-balanced, contact-centric retargeting of one demo (paper Appendix E)."""

from __future__ import annotations

import dataclasses
import logging
import time
from dataclasses import dataclass

import numpy as np
from threadpoolctl import ThreadpoolController

from softact.config import config_to_dict
from softact.demo import Demo
from softact.geometry import matrix_to_quat, quat_to_matrix
from softact.hands.base import SoftHandModel
from softact.hands.spine import QuasiStaticSpineHand
from softact.retarget.config import RetargetConfig
from softact.retarget.result import RetargetResult
from softact.retarget.stage1 import Stage1Result, run_stage1
from softact.retarget.stage2 import JacobianTracker, clamp_norm, contact_pull
from softact.retarget.surface import HandSurface

log = logging.getLogger(__name__)
# Finding the BLAS libraries costs ~2 ms per lookup: do it once.
_THREADPOOLS = ThreadpoolController()


@dataclass(frozen=True)
class RetargetTimings:
    """Wall-clock seconds spent in each stage of one :func:`retarget` call."""

    surface: float
    stage1: float
    stage2: float

    @property
    def total(self) -> float:
        """Sum of the stages, s."""
        return self.surface + self.stage1 + self.stage2


def hand_description(hand: SoftHandModel) -> dict[str, object]:
    """JSON-able description of a hand model (its config fields plus the model name)."""
    cfg = getattr(hand, "config", None)
    desc: dict[str, object] = config_to_dict(cfg) if dataclasses.is_dataclass(cfg) else {}
    desc["model"] = type(hand).__name__
    desc["num_fingers"] = hand.num_fingers
    desc["actuation_dim"] = hand.actuation_dim
    return desc


def shared_finger_offsets(hand: SoftHandModel, mapping: np.ndarray) -> np.ndarray:
    """EE-frame offset of each robot finger from the mean base of the fingers sharing its human finger.

    Robot fingers that track the same human fingertip keep their base spacing, so they move as
    a parallel group instead of converging on one point. ``(N_f, 3)``, m (zero when unshared).
    """
    base = hand.base_positions
    offsets = np.zeros_like(base)
    for r in np.unique(mapping):
        group = np.flatnonzero(mapping == r)
        if group.size > 1:
            offsets[group] = base[group] - base[group].mean(axis=0)
    return offsets


def retarget(
    demo: Demo,
    hand: SoftHandModel | None = None,
    config: RetargetConfig | None = None,
    *,
    demo_path: str = "",
    timings: list[RetargetTimings] | None = None,
) -> RetargetResult:
    """Retarget ``demo`` onto ``hand`` (Stage 1 offline, then Stage 2 frame by frame).

    Args:
        demo: A validated demonstration.
        hand: Robot hand model; default: :class:`QuasiStaticSpineHand` from ``config.hand``.
        config: Retargeter settings; default :class:`RetargetConfig()`.
        demo_path: Recorded in the output.
        timings: If given, a :class:`RetargetTimings` is appended to it.

    Returns:
        The trajectory in ``softact-retarget/1`` form.
    """
    cfg = config or RetargetConfig()
    hand = hand or QuasiStaticSpineHand(cfg.hand)
    rng = np.random.default_rng(cfg.seed)
    # Every matrix here is tiny (3×14 Jacobians, a few dozen contacts): a multi-threaded BLAS
    # only pays thread start-up on each call (measured 5-10x slower on 2 cores).
    with _THREADPOOLS.limit(limits=1, user_api="blas"):
        t0 = time.perf_counter()
        surface = HandSurface.from_demo(demo, reference_frame=cfg.stage1.geodesic_frame)
        t1 = time.perf_counter()
        s1 = run_stage1(demo, surface, hand, cfg.stage1, method=cfg.method, rng=rng)
        t2 = time.perf_counter()
        traj = _run_stage2(demo, surface, hand, cfg, s1)
        t3 = time.perf_counter()
    if timings is not None:
        timings.append(RetargetTimings(t1 - t0, t2 - t1, t3 - t2))
    err = traj["fingertip_target"] - traj["fingertip_actual"]
    rmse = np.sqrt(np.mean(np.sum(err**2, axis=-1), axis=0))
    return RetargetResult(
        fps=demo.fps, method=cfg.method, task=demo.task or "", demo=demo_path, finger_loads=s1.loads,
        finger_allocation=s1.allocation, finger_mapping=s1.mapping, tracking_rmse=rmse,
        alignment_scale=s1.alignment.scale, alignment_rotation=s1.alignment.rotation,
        alignment_translation=s1.alignment.translation, workspace_overlap=s1.overlap,
        hand=hand_description(hand), config=config_to_dict(cfg), object_pose=demo.object_pose, **traj,
    )


def _run_stage2(demo: Demo, surface: HandSurface, hand: SoftHandModel, cfg: RetargetConfig, s1: Stage1Result) -> dict[str, np.ndarray]:
    c2 = cfg.stage2
    refine = cfg.method == "softact" and c2.refine
    T, nf = demo.num_frames, hand.num_fingers
    align = s1.alignment
    mapping = s1.mapping
    offsets = shared_finger_offsets(hand, mapping)
    rot_w = quat_to_matrix(demo.wrist_pose[:, 3:])
    pos_w = demo.wrist_pose[:, :3]
    # Baseline EE pose: the wrist frame carried through the alignment so that the fingertip
    # envelope centroid stays where the human's is in the world.
    centre_h = s1.envelopes.reshape(-1, 3).mean(axis=0)
    rot_ee = rot_w @ align.rotation.T
    pos_ee = pos_w + rot_w @ centre_h - rot_ee @ align.apply(centre_h)
    ee_pose = np.concatenate([pos_ee, matrix_to_quat(rot_ee)], axis=1)
    reference = align.apply(s1.envelopes[:, mapping]) + offsets  # (T, N_f, 3)
    refinement = np.zeros((T, nf, 3))
    if refine and demo.contact_frame.size:
        tip_dist = surface.geodesics.distances(surface.tip_vertex[mapping])  # (N_f, V)
        tips_world = demo.joints[:, demo.fingertip_joints[mapping]]  # (T, N_f, 3)
        delta_w = contact_pull(
            tips_world, tip_dist[:, surface.contact_vertex], demo.contact_point, demo.contact_force,
            decay=c2.contact_decay, epsilon=c2.epsilon, contact_frame=demo.contact_frame,
        )  # (T, N_f, 3), world frame; zero on frames without contacts
        # World → wrist frame (row vectors: δ R), then the Stage 1 similarity into the EE frame.
        refinement = clamp_norm(align.apply_vector(np.einsum("tni,tij->tnj", delta_w, rot_w)), c2.delta_max)
    target = reference + refinement
    actuation, actual = JacobianTracker(hand, c2).track(target)
    return {
        "ee_pose": ee_pose, "fingertip_reference": reference, "fingertip_target": target,
        "fingertip_actual": actual, "actuation": actuation, "refinement": refinement,
    }
