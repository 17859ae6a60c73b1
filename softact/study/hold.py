"""The hold test and task success of a contact trajectory (issue 7; steps 4–5 of :mod:`softact.study.contact`).

:func:`wrench_margin` is the LP over force-bounded frictional point contacts (linearised Coulomb
cones) that decides whether the touching pads can resist the task wrench at one frame;
:func:`evaluate_grasp` runs it over a trajectory's load frames, applies the drop model and the
pose tolerances, and reports the diagnostics of the study's tables.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from scipy.optimize import linprog

from softact.study.contact import LOAD_CARRIED, ContactConfig, FingertipContacts, TaskScene
from softact.synth.contacts import tangent_basis


def wrench_margin(points: np.ndarray, normals: np.ndarray, max_normal: np.ndarray, centre: np.ndarray, wrench: np.ndarray,
                  *, friction: float, edges: int = 8, rows: np.ndarray | None = None, cap: float = 10.0) -> float:
    """Largest scale ``s ≤ cap`` of ``wrench`` that force-bounded frictional point contacts can produce.

    Contact ``i`` applies ``f_i = Σ_k β_ik (−n_i + μ (cos φ_k t1 + sin φ_k t2))`` with ``β ≥ 0``
    (a pyramid with its edges on the Coulomb cone) and normal component ``Σ_k β_ik ≤ max_normal_i``;
    the LP maximises ``s`` subject to ``S [Σ f_i; Σ (p_i − centre) × f_i] = s S w``.

    Args:
        points: ``(k, 3)`` contact points, m.
        normals: ``(k, 3)`` outward unit object normals.
        max_normal: ``(k,)`` largest normal force of each contact, N.
        centre: ``(3,)`` point the torques are taken about (the centre of mass), m.
        wrench: ``(6,)`` force (N) and torque (N·m) the contacts must apply to the object.
        friction: μ.
        edges: Pyramid edges.
        rows: ``(r, 6)`` components of the wrench that must balance (default: all six).
        cap: Upper bound of ``s`` (returned when nothing needs balancing).

    Returns:
        The margin ``s`` (≥ 1: the contacts can resist the wrench).

    Raises:
        RuntimeError: The LP solver fails (it cannot be infeasible: β = 0, s = 0 is feasible).
    """
    sel = np.eye(6) if rows is None else np.asarray(rows, dtype=np.float64).reshape(-1, 6)
    target = sel @ np.asarray(wrench, dtype=np.float64)
    if sel.shape[0] == 0 or np.linalg.norm(target) < 1e-12:
        return float(cap)
    p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    keep = np.asarray(max_normal, dtype=np.float64).reshape(-1) > 0
    p, n, fmax = p[keep], np.asarray(normals, dtype=np.float64).reshape(-1, 3)[keep], np.asarray(max_normal, dtype=np.float64).reshape(-1)[keep]
    k = len(p)
    if k == 0:
        return 0.0
    t1, t2 = tangent_basis(n)
    phi = 2 * np.pi * np.arange(edges) / edges
    gens = -n[:, None] + friction * (np.cos(phi)[None, :, None] * t1[:, None] + np.sin(phi)[None, :, None] * t2[:, None])  # (k, m, 3)
    g = gens.reshape(-1, 3)
    arm = np.repeat(p - np.asarray(centre, dtype=np.float64), edges, axis=0)
    cols = sel @ np.concatenate([g.T, np.cross(arm, g).T], axis=0)  # (r, k m)
    nv = k * edges
    a_eq = np.concatenate([cols, -target[:, None]], axis=1)
    a_ub = np.zeros((k, nv + 1))
    for i in range(k):
        a_ub[i, i * edges : (i + 1) * edges] = 1.0
    c = np.zeros(nv + 1)
    c[-1] = -1.0
    res = linprog(c, A_ub=a_ub, b_ub=fmax, A_eq=a_eq, b_eq=np.zeros(len(target)),
                  bounds=[(0, None)] * nv + [(0, cap)], method="highs")
    if res.status != 0:
        raise RuntimeError(f"wrench_margin: linprog failed ({res.message})")
    return float(-res.fun)


def _angle_deg(r_a: np.ndarray, r_b: np.ndarray) -> float:
    cos = (np.trace(r_a.T @ r_b) - 1.0) / 2.0
    return float(np.degrees(np.arccos(np.clip(cos, -1.0, 1.0))))


def _one_sided(contacts: FingertipContacts, frames: np.ndarray) -> float:
    """Fraction of ``frames`` with contact whose touching pads' normals are all within 90° of each other."""
    flags = []
    for t in frames:
        n = contacts.normal[t, contacts.active[t]]
        if len(n):
            flags.append(bool(np.min(n @ n.T) >= -1e-6))  # no two pads more than 90° apart: none opposes another
    return float(np.mean(flags)) if flags else 0.0


def evaluate_grasp(contacts: FingertipContacts, scene: TaskScene, cfg: ContactConfig) -> dict[str, Any]:
    """Task success of one trajectory (module docstring, steps 4–5).

    Returns:
        ``success`` (bool), ``hold_fraction`` (fraction of load frames with margin ≥ 1),
        ``margin_median``, ``drop_frame`` (None when never dropped), ``position_error`` (m) and
        ``angle_error_deg`` at the end of the hold phase, ``load_frames``, ``contact_fingers_mean``
        (mean number of touching fingers over load frames), ``geometric_hold_fraction`` (fraction
        of every ``closure_stride``-th load frame whose touching pads could hold the object with
        normal forces up to ``closure_force``: the contact geometry alone), ``normal_force_median``
        (median over load frames of the summed pad normal forces, N), ``one_sided_fraction`` (of the
        load frames with contact, those whose touching pads' normals are pairwise within 90°: all
        pads on one side of the object), ``body_contacts_mean`` and ``body_force_median`` (touching finger-body
        capsules and their summed normal-force bound, N, with ``finger_bodies``; else 0), ``body_through_mean``
        (capsules whose axis passed into the object, not counted) and ``margins``.
        With ``finger_bodies`` the touching capsules join the pads in both LPs.
    """
    frames = scene.load_frames()
    margins = np.zeros(len(frames))
    bodies = contacts.bodies

    def touching(t: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Points, normals and normal-force bounds of the pads (and finger bodies) touching at frame t."""
        act = contacts.active[t]
        p, n, f = contacts.point[t, act], contacts.normal[t, act], contacts.force[t, act]
        if bodies is not None:
            b = bodies.active[t]
            p, n, f = np.concatenate([p, bodies.point[t][b]]), np.concatenate([n, bodies.normal[t][b]]), np.concatenate([f, bodies.force[t][b]])
        return p, n, f

    for j, t in enumerate(frames):
        p, n, f = touching(int(t))
        if not len(f):
            continue
        margins[j] = wrench_margin(p, n, f, scene.object_pose[t, :3], scene.wrench[t], friction=cfg.friction,
                                   edges=cfg.pyramid_edges, rows=scene.rows(int(t)), cap=cfg.margin_cap)
    held = margins >= 1.0 - 1e-9
    # Diagnostic: could the touching pads hold with (almost) unbounded squeeze? Separates a
    # wrong contact geometry (pads all on one side or on top) from too little grip force.
    closure = []
    for t in frames[:: cfg.closure_stride]:
        p, n, f = touching(int(t))
        closure.append(bool(len(f)) and wrench_margin(
            p, n, np.full(len(f), cfg.closure_force), scene.object_pose[t, :3], scene.wrench[t], friction=cfg.friction,
            edges=cfg.pyramid_edges, rows=scene.rows(int(t)), cap=cfg.margin_cap) >= 1.0 - 1e-9)
    drop: int | None = None
    run = 0
    for j, ok in enumerate(held):
        run = 0 if ok else run + 1
        if run > cfg.max_slip_frames:
            drop = int(frames[j - run + 1])
            break
    end = scene.end_frame
    rot = scene.rotation
    pos_final, rot_final = scene.object_pose[end, :3].copy(), rot[end]
    if drop is None:
        pos_ach, rot_ach = pos_final, rot_final
    else:
        pos_ach, rot_ach = scene.object_pose[drop, :3].copy(), rot[drop]
        if scene.load[drop] == LOAD_CARRIED:
            pos_ach[2] = scene.obj.bottom  # falls back to the table
    pos_err = float(np.linalg.norm(pos_ach - pos_final))
    ang_err = _angle_deg(rot_ach, rot_final)
    frac = float(held.mean()) if len(frames) else 1.0
    pose_ok = pos_err <= cfg.position_tolerance and ang_err <= cfg.angle_tolerance_deg
    return {
        "success": bool(frac >= cfg.hold_fraction and pose_ok), "hold_fraction": frac,
        "margin_median": float(np.median(margins)) if len(frames) else float(cfg.margin_cap),
        "drop_frame": drop, "position_error": pos_err, "angle_error_deg": ang_err, "load_frames": len(frames),
        "contact_fingers_mean": float(contacts.active[frames].sum(axis=1).mean()) if len(frames) else 0.0,
        "geometric_hold_fraction": float(np.mean(closure)) if closure else 1.0,
        "normal_force_median": float(np.median(contacts.force[frames].sum(axis=1))) if len(frames) else 0.0,
        "one_sided_fraction": _one_sided(contacts, frames),
        "body_contacts_mean": float(bodies.active[frames].sum(axis=(1, 2)).mean()) if bodies is not None and len(frames) else 0.0,
        "body_force_median": float(np.median(bodies.force[frames].sum(axis=(1, 2)))) if bodies is not None and len(frames) else 0.0,
        "body_through_mean": float(bodies.through[frames].sum(axis=(1, 2)).mean()) if bodies is not None and len(frames) else 0.0,
        "margins": margins.tolist(),
    }
