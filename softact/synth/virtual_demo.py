"""Scripted virtual human demonstrations in the ``softact-demo/1`` format.

A demo is approach (no contact) → close the fingers until they touch (see
:mod:`softact.synth.grasp`) → squeeze while the object still rests on its support → task motion
(twist in a socket, lift, reorientation by the wrist) → hold → for the pick tasks, place the
object back on the table and release it (fingers open, hand retreats). After the squeeze the object moves rigidly
with the hand. Per frame, contacts are hand vertices touching the object (a few per phalanx) and
their forces solve a friction-pyramid NNLS (:func:`softact.synth.contacts.solve_contact_forces`) so
that, while the hand carries the object, the contact forces plus gravity equal m·a and the torques
equal the rate of change of angular momentum. While the table or socket supports the object the
hand applies only its squeeze (normal forces), except during the twist where the hand must supply
the socket's resisting torque.
"""

from __future__ import annotations

import json
import logging
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from softact.demo import Demo
from softact.errors import InputError
from softact.synth.contacts import GRAVITY, select_contacts, solve_contact_forces
from softact.synth.grasp import FingerPenetrationError, close_finger, finger_obstacle
from softact.synth.hand import SMALL_HAND, TEMPLATE_HAND, HandTemplate, load_hand, make_hand
from softact.synth.posing import pose_hand
from softact.synth.tasks import TaskSpec, task_spec

log = logging.getLogger(__name__)

PHASES = ("approach", "close", "squeeze", "twist", "lift", "reorient", "hold", "place", "release")
"""Phase names; the demo's ``phase`` extra holds indices into this tuple."""

_TIMELINES: dict[str, tuple[tuple[str, float], ...]] = {
    "default": (
        ("approach", 0.2), ("close", 0.14), ("squeeze", 0.06), ("lift", 0.2), ("hold", 0.15), ("place", 0.13),
        ("release", 0.12),
    ),
    "twist": (("approach", 0.2), ("close", 0.13), ("squeeze", 0.07), ("twist", 0.25), ("lift", 0.17), ("hold", 0.18)),
    "reorient": (("approach", 0.2), ("close", 0.13), ("squeeze", 0.07), ("lift", 0.17), ("reorient", 0.23), ("hold", 0.2)),
}


def _repo_meshes() -> Path:
    return Path(__file__).resolve().parents[2] / "meshes"


def resolve_hand(hand: str | os.PathLike[str] | HandTemplate) -> HandTemplate:
    """Load ``hand``: ``"template"``, ``"small"`` (shipped meshes, generated if absent), a path or a template.

    Raises:
        InputError: A path that does not exist or is not a hand file.
    """
    if isinstance(hand, HandTemplate):
        return hand
    if hand in ("template", "small"):
        path = _repo_meshes() / f"hand_{hand}.npz"
        if path.exists():
            return load_hand(path)
        log.info("%s not found; generating the %s hand", path, hand)
        return make_hand(TEMPLATE_HAND if hand == "template" else SMALL_HAND)
    return load_hand(hand)


def _min_jerk(u: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """s(u) = 10u³ − 15u⁴ + 6u⁵ and its first two derivatives, u clipped to [0, 1]."""
    u = np.clip(u, 0.0, 1.0)
    return 10 * u**3 - 15 * u**4 + 6 * u**5, 30 * u**2 - 60 * u**3 + 30 * u**4, 60 * u - 180 * u**2 + 120 * u**3


@dataclass(frozen=True, eq=False)
class _Trajectory:
    phase: np.ndarray
    progress: np.ndarray
    obj_rot: np.ndarray
    obj_pos: np.ndarray
    lin_acc: np.ndarray
    ang_vel: np.ndarray
    ang_acc: np.ndarray


def _place_object(spec: TaskSpec, template: HandTemplate, angles: np.ndarray | None = None) -> np.ndarray:
    """Grasp point (object origin in the hand frame): x, y from the spec, z from the palm gap
    measured with the hand in pose ``angles`` (the open pre-shape if None)."""
    if spec.palm_gap is None:
        return np.asarray(spec.grasp_point, dtype=np.float64)
    palm = np.flatnonzero(template.vertex_segment == 0)
    _, rest = pose_hand(template, spec.angles_open if angles is None else angles, vertex_subset=palm)
    axes = spec.hand_axes

    def clearance(z: float) -> float:
        gp = np.array([spec.grasp_point[0], spec.grasp_point[1], z])
        return float(np.min(spec.obj.sdf((rest - gp) @ axes.T)))

    # Object below the palm (hand −z side): slide it up until the palm gap is reached.
    lo, hi = -0.25, 0.0  # z of the object origin in the hand frame, m
    if clearance(lo) < spec.palm_gap:
        raise ValueError(f"task {spec.name}: object intersects the palm even far away")
    for _ in range(50):
        mid = 0.5 * (lo + hi)
        if clearance(mid) > spec.palm_gap:
            lo = mid
        else:
            hi = mid
    return np.array([spec.grasp_point[0], spec.grasp_point[1], lo])


def _close_all(spec: TaskSpec, template: HandTemplate, grasp_point: np.ndarray) -> np.ndarray | None:
    """Contact angles ``(5, 4)`` of every closing finger at ``grasp_point``; None if one penetrates."""
    r_oh = spec.hand_axes
    p_oh = -r_oh @ grasp_point
    angles = (spec.angles_idle if spec.angles_idle is not None else spec.angles_closed).copy()
    # The thumb closes last and also stops on the (already closed) fingers it wraps over.
    order = [f for f in spec.closing_fingers if f != 0] + [0] * (0 in spec.closing_fingers)
    for f in order:
        start = angles.copy()
        start[f] = spec.angles_open[f]
        obstacle = None
        if f == 0:
            joints, _ = pose_hand(template, start, r_oh, p_oh, vertex_subset=np.zeros(0, dtype=np.int64))
            obstacle = finger_obstacle(template, joints, (1, 2, 3, 4))
        try:
            closed, touched = close_finger(
                template, spec.obj, f, start, spec.angles_closed, r_oh, p_oh,
                penetration=spec.penetration, sequential=f in spec.sequential_closing, obstacle=obstacle,
            )
        except FingerPenetrationError:
            return None
        if not touched:
            log.debug("task %s: finger %d closed fully without touching the object", spec.name, f)
        angles[f] = closed[f]
    return angles


def _hold_quality(spec: TaskSpec, template: HandTemplate, grasp_point: np.ndarray, angles: np.ndarray,
                  gravity_obj: np.ndarray) -> tuple[float, float]:
    """(wrench residual N, total normal force N) of holding the object still against gravity."""
    r_oh = spec.hand_axes
    _, verts = pose_hand(template, angles, r_oh, -r_oh @ grasp_point)
    ids = select_contacts(verts, template.vertex_segment, spec.obj.sdf(verts))
    weight = spec.obj.mass * float(np.linalg.norm(gravity_obj))
    if ids.size == 0:
        return weight, 0.0
    normals = spec.obj.normal(verts[ids])
    forces, residual = solve_contact_forces(
        verts[ids], normals, np.zeros(3), np.concatenate([-spec.obj.mass * gravity_obj, np.zeros(3)]),
        friction=spec.friction, min_normal_force=spec.min_normal_force,
    )
    return residual, float(-np.einsum("ij,ij->", forces, normals))


def _choose_grasp(spec: TaskSpec, template: HandTemplate, gravity_obj: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Grasp point and contact angles: the task's nominal grasp if it can hold the object still,
    else the candidate within ±8 mm (3×3×3 grid) that can, with the least total normal force.

    Raises:
        InputError: If no candidate grasp of this hand can hold the object.
    """
    nominal = _place_object(spec, template)
    weight = spec.obj.mass * float(np.linalg.norm(gravity_obj))
    angles = _close_all(spec, template, nominal)
    if angles is not None and spec.palm_gap is not None:
        # The palm skin near the thumb moves with the thumb: re-place against the closed hand.
        nominal = _place_object(spec, template, angles)
        angles = _close_all(spec, template, nominal)
    if angles is not None and _hold_quality(spec, template, nominal, angles, gravity_obj)[0] < 0.005 * weight:
        return nominal, angles
    best: tuple[float, np.ndarray, np.ndarray] | None = None
    steps = (-0.008, 0.0, 0.008)
    for dx in steps:
        for dy in steps:
            for dz in steps:
                cand = nominal + np.array([dx, dy, dz])
                a = _close_all(spec, template, cand)
                if a is None:
                    continue
                residual, total = _hold_quality(spec, template, cand, a, gravity_obj)
                if residual < 0.005 * weight and (best is None or total < best[0]):
                    best = (total, cand, a)
    if best is None:
        raise InputError(f"task {spec.name}: this hand cannot hold the {spec.obj.kind} in any candidate grasp "
                         "(try the template or small hand)")
    log.info("task %s: nominal grasp cannot hold the object; using grasp point %s", spec.name, np.round(best[1], 4))
    return best[1], best[2]


def _timeline(spec: TaskSpec, n: int, fps: float) -> _Trajectory:
    key = "twist" if spec.twist_angle else ("reorient" if spec.reorient_angle else "default")
    segments = _TIMELINES[key]
    t = np.arange(n) / fps
    duration = n / fps
    bounds = np.cumsum([0.0] + [f for _, f in segments]) * duration
    phase = np.zeros(n, dtype=np.int64)
    progress = np.zeros(n)
    for k, (name, _) in enumerate(segments):
        sel = (t >= bounds[k]) & (t < bounds[k + 1] if k < len(segments) - 1 else np.ones(n, bool))
        phase[sel] = PHASES.index(name)
        progress[sel] = (t[sel] - bounds[k]) / (bounds[k + 1] - bounds[k])
    rot = np.tile(np.eye(3), (n, 1, 1))
    pos = np.zeros((n, 3))
    lin_acc = np.zeros((n, 3))
    ang_vel = np.zeros((n, 3))
    ang_acc = np.zeros((n, 3))
    base = np.array([0.0, 0.0, spec.obj.bottom])
    up = np.array([0.0, 0.0, 1.0])
    ex = np.array([1.0, 0.0, 0.0])
    for k, (name, _) in enumerate(segments):
        seg_t = bounds[k + 1] - bounds[k]
        u = (t - bounds[k]) / seg_t
        s, ds, dds = _min_jerk(u)
        inside = (u >= 0) & (u <= 1)
        if name == "twist":
            ang = spec.twist_angle * s
            rot = Rotation.from_rotvec(up[None] * ang[:, None]).as_matrix() @ rot
            ang_vel += np.where(inside[:, None], up * spec.twist_angle * ds[:, None] / seg_t, 0.0)
            ang_acc += np.where(inside[:, None], up * spec.twist_angle * dds[:, None] / seg_t**2, 0.0)
        elif name in ("lift", "place"):
            height = spec.lift_height if name == "lift" else -spec.lift_height
            pos += up * height * s[:, None]
            lin_acc += np.where(inside[:, None], up * height * dds[:, None] / seg_t**2, 0.0)
        elif name == "reorient":
            ang = spec.reorient_angle * s
            rot = Rotation.from_rotvec(ex[None] * ang[:, None]).as_matrix() @ rot
            ang_vel += np.where(inside[:, None], ex * spec.reorient_angle * ds[:, None] / seg_t, 0.0)
            ang_acc += np.where(inside[:, None], ex * spec.reorient_angle * dds[:, None] / seg_t**2, 0.0)
    return _Trajectory(phase, progress, rot, pos + base, lin_acc, ang_vel, ang_acc)


def _quat_wxyz(rot: np.ndarray) -> np.ndarray:
    q = Rotation.from_matrix(rot).as_quat()  # x, y, z, w
    q = np.concatenate([q[:, 3:], q[:, :3]], axis=1)
    return q * np.where(q[:, :1] < 0, -1.0, 1.0)


def hold_frame(demo: Demo) -> int:
    """Index of the middle frame of the demo's ``hold`` phase (the last frame if it has none)."""
    if "phase" not in demo.extras or "phase_names" not in demo.extras:
        return demo.num_frames - 1
    names = str(demo.extras["phase_names"]).split(",")
    hold = np.flatnonzero(np.asarray(demo.extras["phase"]) == names.index("hold")) if "hold" in names else []
    return int(hold[len(hold) // 2]) if len(hold) else demo.num_frames - 1


def make_demo(
    task: str,
    *,
    hand: str | os.PathLike[str] | HandTemplate = "template",
    fps: float = 60.0,
    duration: float = 3.0,
    seed: int = 0,
) -> Demo:
    """Script the virtual demonstration ``task`` with the given hand.

    Args:
        task: One of :data:`softact.synth.tasks.TASKS`.
        hand: ``"template"``, ``"small"``, a ``softact-hand/1`` path, or a :class:`HandTemplate`.
        fps: Frame rate, 1/s (≥ 10).
        duration: Length, s (0.5–20).
        seed: Seeds the small random variation of the approach path (±5 mm) so repeated seeds
            give identical files and different seeds give slightly different demos.

    Returns:
        A validated-ready :class:`~softact.demo.Demo` (float32 large arrays) with extras
        ``object_mass`` (kg), ``object_kind``, ``object_inertia`` (kg·m²), ``contact_normal``
        (object outward normals), ``contact_vertex`` (hand vertex index of each contact),
        ``phase`` (index into ``phase_names`` per frame), ``phase_names``, ``object_supported``
        (1 where a table or socket carries the object), ``seed`` and ``synth_config`` (JSON of the
        task, hand config, object, friction, squeeze force, grasp point and contact angles).

    Raises:
        InputError: Unknown task, bad fps/duration, or an unreadable hand file.
    """
    if not (np.isfinite(fps) and 10.0 <= fps <= 1000.0):
        raise InputError(f"fps must be in [10, 1000] frames/s, got {fps}")
    if not (np.isfinite(duration) and 0.5 <= duration <= 20.0):
        raise InputError(f"duration must be in [0.5, 20] s, got {duration}")
    spec = task_spec(task)
    template = resolve_hand(hand)
    rng = np.random.default_rng(seed)
    n = max(int(round(fps * duration)), 2)
    obj = spec.obj
    traj = _timeline(spec, n, fps)
    gravity_obj = traj.obj_rot[-1].T @ GRAVITY  # gravity in the object frame on the final hold
    grasp_point, angles_contact = _choose_grasp(spec, template, gravity_obj)
    r_oh = spec.hand_axes
    p_oh = -r_oh @ grasp_point
    jitter = rng.uniform(-0.005, 0.005, size=3)
    approach = (spec.approach_offset + jitter) if spec.approach_offset.any() else jitter
    # Hand pose per frame, in the world: object pose ∘ grasp, plus the approach offset.
    phase_name = np.array(PHASES)[traj.phase]
    s_app, _, _ = _min_jerk(np.where(phase_name == "approach", traj.progress, 1.0))
    s_ret, _, _ = _min_jerk(np.where(phase_name == "release", traj.progress, 0.0))
    offset_h = approach[None] * (1.0 - s_app + s_ret)[:, None]
    hand_rot = traj.obj_rot @ r_oh
    hand_pos = traj.obj_pos + np.einsum("tij,j->ti", traj.obj_rot, p_oh) + np.einsum("tij,tj->ti", hand_rot, offset_h)
    s_close, _, _ = _min_jerk(np.select(
        [phase_name == "approach", phase_name == "close", phase_name == "release"],
        [0.0, traj.progress, 1.0 - traj.progress], 1.0,
    ))
    angles = spec.angles_open[None] + s_close[:, None, None] * (angles_contact - spec.angles_open)[None]
    joints, verts = pose_hand(template, angles, hand_rot, hand_pos)
    supported = np.isin(phase_name, ["approach", "close", "squeeze", "twist", "release"])
    squeeze = spec.min_normal_force * np.select(
        [phase_name == "squeeze", np.isin(phase_name, ["approach", "close"]), phase_name == "release"],
        [0.2 + 0.8 * traj.progress, 0.2, 1.0 - 0.8 * traj.progress], 1.0,
    )
    frames, points, forces, normals, vids = [], [], [], [], []
    inertia = obj.inertia
    residuals = []
    for t in range(n):
        local = (verts[t] - traj.obj_pos[t]) @ traj.obj_rot[t]
        dist = obj.sdf(local)
        ids = select_contacts(local, template.vertex_segment, dist)
        if ids.size == 0:
            continue
        nrm = obj.normal(local[ids]) @ traj.obj_rot[t].T
        pts = verts[t, ids]
        if supported[t] and phase_name[t] != "twist":
            f_obj = -nrm * squeeze[t]
        else:
            i_w = traj.obj_rot[t] @ inertia @ traj.obj_rot[t].T
            torque = i_w @ traj.ang_acc[t] + np.cross(traj.ang_vel[t], i_w @ traj.ang_vel[t])
            if phase_name[t] == "twist":
                axis = traj.obj_rot[t] @ np.array([0.0, 0.0, 1.0])
                force = np.zeros(3)
                torque = torque + spec.twist_torque * np.sign(spec.twist_angle) * axis
            else:
                force = obj.mass * (traj.lin_acc[t] - GRAVITY)
            f_obj, res = solve_contact_forces(
                pts, nrm, traj.obj_pos[t], np.concatenate([force, torque]),
                friction=spec.friction, min_normal_force=squeeze[t],
            )
            residuals.append(res)
        frames.append(np.full(len(ids), t))
        points.append(pts)
        forces.append(-f_obj)
        normals.append(nrm)
        vids.append(ids)
    if residuals and max(residuals) > 0.02 * obj.mass * 9.81:
        log.warning("task %s: worst wrench residual %.4f N (weight %.3f N)", task, max(residuals), obj.mass * 9.81)
    cat = lambda xs, shape: np.concatenate(xs) if xs else np.zeros(shape)  # noqa: E731
    ov, of = obj.mesh()
    return Demo(
        fps=float(fps),
        hand_faces=template.faces.astype(np.int32),
        hand_vertices=verts.astype(np.float32),
        joints=joints.astype(np.float32),
        joint_parents=template.joint_parents.astype(np.int64),
        joint_finger=template.joint_finger.astype(np.int64),
        fingertip_joints=template.fingertip_joints.astype(np.int64),
        wrist_pose=np.concatenate([hand_pos, _quat_wxyz(hand_rot)], axis=1),
        contact_frame=cat(frames, (0,)).astype(np.int64),
        contact_point=cat(points, (0, 3)).astype(np.float32),
        contact_force=cat(forces, (0, 3)).astype(np.float32),
        vertex_finger=template.vertex_finger.astype(np.int8),
        object_pose=np.concatenate([traj.obj_pos, _quat_wxyz(traj.obj_rot)], axis=1),
        object_vertices=ov.astype(np.float32),
        object_faces=of.astype(np.int32),
        task=task,
        extras={
            "object_mass": np.array(float(obj.mass)),
            "object_kind": np.array(obj.kind),
            "object_inertia": inertia.astype(np.float64),
            "contact_normal": cat(normals, (0, 3)).astype(np.float32),
            "contact_vertex": cat(vids, (0,)).astype(np.int64),
            "phase": traj.phase.astype(np.int8),
            "phase_names": np.array(",".join(PHASES)),
            "object_supported": supported.astype(np.int8),
            "seed": np.array(int(seed)),
            "synth_config": np.array(json.dumps({
                "generator": "softact.synth.make_demo", "task": task, "fps": float(fps), "duration": float(duration),
                "seed": int(seed), "hand": template.config, "object": {"kind": obj.kind, "mass": obj.mass, **obj.params},
                "friction": spec.friction, "min_normal_force": spec.min_normal_force,
                "grasp_point": grasp_point.tolist(), "contact_angles_deg": np.rad2deg(angles_contact).round(3).tolist(),
            }, sort_keys=True, default=float)),
        },
    )
