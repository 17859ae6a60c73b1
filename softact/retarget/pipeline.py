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
from softact.errors import ConfigError
from softact.geometry import matrix_to_quat, quat_to_matrix
from softact.hands.base import SoftHandModel
from softact.hands.spine import QuasiStaticSpineHand
from softact.retarget.config import RetargetConfig
from softact.retarget.result import RetargetResult
from softact.retarget.stage1 import Stage1Result, run_stage1
from softact.retarget.finger_forces import contact_normals, demo_finger_forces
from softact.retarget.stage2 import JacobianTracker, clamp_norm, contact_pull, feasible_force, force_moments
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


def tracking_hand(hand: SoftHandModel, pad_radius: float) -> SoftHandModel:
    """The hand whose "fingertip" is the point Stage 2 tracks: the pad centre of a spine hand.

    For a :class:`QuasiStaticSpineHand` with ``pad_radius > 0`` this is the same spine with the
    fingertip ``pad_radius`` closer to the spine along the last capsule (the centre of the spherical
    pad, which touches an object at ``pad centre − pad_radius · n``, like the skeleton fingertip of a
    human finger sits behind its skin); any other hand is returned unchanged (its fingertip).
    """
    if pad_radius <= 0 or not isinstance(hand, QuasiStaticSpineHand):
        return hand
    cfg = hand.config
    if pad_radius > cfg.tip_offset + 1e-12:
        raise ConfigError(f"stage2.pad_radius: must be <= the hand's tip_offset = {cfg.tip_offset} m, got {pad_radius}")
    return QuasiStaticSpineHand(dataclasses.replace(cfg, tip_offset=max(cfg.tip_offset - pad_radius, 0.0)))


def effective_pad_radius(hand: SoftHandModel, pad_radius: float) -> float:
    """The pad radius Stage 2 uses with ``hand``: ``pad_radius`` for a spine hand, else 0 m.

    A hand without a pad model (anything but a :class:`QuasiStaticSpineHand`) is tracked and
    refined at its fingertip point: its contact targets are the demo's contact points themselves.

    Raises:
        ConfigError: ``pad_radius`` exceeds the spine hand's ``tip_offset`` (the pad centre must lie
            on the last capsule).
    """
    if not isinstance(hand, QuasiStaticSpineHand):
        if pad_radius > 0:
            log.warning("stage2.pad_radius: %s has no pad model; Stage 2 tracks and refines its fingertip point", type(hand).__name__)
        return 0.0
    tip = hand.config.tip_offset
    if pad_radius > tip + 1e-12:
        raise ConfigError(
            f"stage2.pad_radius: must be <= the hand's tip_offset = {tip} m (the pad centre lies on the last capsule), got {pad_radius}"
        )
    return float(pad_radius)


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
    pad = effective_pad_radius(hand, cfg.stage2.pad_radius)
    hand = tracking_hand(hand, pad)
    # The file describes the hand whose "fingertip" is the tracked point (a spine hand's tip_offset
    # shortened by the pad radius), so a consumer that rebuilds it reproduces fingertip_actual;
    # ``pad_radius`` says how far the physical fingertip lies beyond it.
    description = hand_description(hand)
    description["pad_radius"] = pad
    rng = np.random.default_rng(cfg.seed)
    # Every matrix here is tiny (3×14 Jacobians, a few dozen contacts): a multi-threaded BLAS
    # only pays thread start-up on each call (measured 5-10x slower on 2 cores).
    with _THREADPOOLS.limit(limits=1, user_api="blas"):
        t0 = time.perf_counter()
        surface = HandSurface.from_demo(demo, reference_frame=cfg.stage1.geodesic_frame)
        t1 = time.perf_counter()
        s1 = run_stage1(demo, surface, hand, cfg.stage1, method=cfg.method, rng=rng)
        t2 = time.perf_counter()
        traj = _run_stage2(demo, surface, hand, cfg, s1, pad)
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
        hand=description, config=config_to_dict(cfg), object_pose=demo.object_pose, **traj,
    )


def pad_contact_targets(demo: Demo, pad_radius: float) -> np.ndarray:
    """Where a pad centre must be to touch the object at each demo contact: ``c_j + r n_j``, ``(K, 3)`` m.

    ``n_j`` is the object's outward normal at the contact (the demo's ``contact_normal`` extra), or
    else the direction of the contact force on the hand (inside the friction cone about it).

    Raises:
        InputError: A ``contact_normal`` extra that is not one non-zero normal per contact.
    """
    points = np.asarray(demo.contact_point, dtype=np.float64)
    if pad_radius <= 0 or points.shape[0] == 0:
        return points
    normal = contact_normals(demo)
    if normal is None:
        normal = np.asarray(demo.contact_force, dtype=np.float64)
        normal = normal / np.maximum(np.linalg.norm(normal, axis=1, keepdims=True), 1e-12)
    return points + pad_radius * normal


def _run_stage2(
    demo: Demo, surface: HandSurface, hand: SoftHandModel, cfg: RetargetConfig, s1: Stage1Result, pad_radius: float,
) -> dict[str, np.ndarray]:
    """Stage 2 on the tracking hand; ``pad_radius`` (m) is the pad actually modelled (0: none)."""
    c2 = cfg.stage2
    refine = cfg.method == "softact" and c2.refine
    push = cfg.method == "softact" and c2.force_feedforward > 0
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
        # The robot fingertip targets in the world: the pull goes from where the robot finger is
        # told to be to where the demo's contacts are, both unscaled (the object is the same size).
        targets_world = pos_ee[:, None, :] + np.einsum("tij,tnj->tni", rot_ee, reference)  # (T, N_f, 3)
        delta_w = contact_pull(
            targets_world, tip_dist[:, surface.contact_vertex], pad_contact_targets(demo, pad_radius), demo.contact_force,
            decay=c2.contact_decay, epsilon=c2.epsilon, contact_frame=demo.contact_frame,
        )  # (T, N_f, 3), world frame; zero on frames without contacts
        # World → EE frame (row vectors: δ R_ee), a rotation only.
        refinement = clamp_norm(np.einsum("tni,tij->tnj", delta_w, rot_ee), c2.delta_max)
    target = reference + refinement
    tracked, actual = JacobianTracker(hand, c2).track(target)
    actuation = tracked
    feedforward = np.zeros_like(tracked)
    if push and demo.contact_frame.size:
        # Force each robot finger applies to the object (the demo stores forces on the hand), EE frame.
        push_w = -demo_finger_forces(demo, mapping, normal_only=c2.force_component == "normal", vertex_finger=surface.vertex_finger)
        push_ee = c2.force_feedforward * np.einsum("tni,tij->tnj", push_w, rot_ee)
        # J_θ at the tracked point (the pad centre of a spine hand); other hands: their analytic spine.
        spine = hand if isinstance(hand, QuasiStaticSpineHand) else tracking_hand(QuasiStaticSpineHand(cfg.hand), c2.pad_radius)
        moments = force_moments(spine, tracked, spine.config.joint_stiffness)
        lo, hi = hand.actuation_limits()
        delivered = feasible_force(tracked, moments, push_ee, lo, hi)  # the closest force the limits allow
        wanted = float(np.linalg.norm(push_ee, axis=-1).sum())
        if wanted > 0:
            log.info("force feed-forward: delivers %.0f %% of the demonstrated force (sum of norms over fingers and frames)",
                     100 * float(np.linalg.norm(delivered, axis=-1).sum()) / wanted)
        feedforward = np.einsum("tfai,tfi->tfa", moments, delivered)
        actuation = np.clip(tracked + feedforward, lo, hi)
        feedforward = actuation - tracked
    return {
        "ee_pose": ee_pose, "fingertip_reference": reference, "fingertip_target": target,
        "fingertip_actual": actual, "actuation": actuation, "refinement": refinement, "force_feedforward": feedforward,
    }
