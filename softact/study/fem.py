"""Open-loop replay of retargeted actuation in the Newton FEM soft-hand simulator (``--replay fem``).

All trajectories are replayed at once, one world each, in one model (``softact.sim``): the
FEM hand with the spine geometry, stiffness and limits of the quasi-static hand they were
retargeted for (the same mapping as ``softact eval --hand sim``), or with the joint stiffness
``joint_stiffness`` when the planning hand is a calibrated surrogate of the FEM finger. Per world:

1. the EE is placed at the first frame's pose, the first frame's actuation applied, and the hand
   settled (kinetic damping, at most ``settle_time``);
2. for every later frame ``t`` the frame's command is held for ``1/fps`` (1 ms steps; step counts
   alternate so the replay keeps the demo's clock) while the EE moves linearly from pose ``t−1``
   to pose ``t`` (``follow_ee``; quaternions by normalised linear interpolation), then the
   fingertips are read in the EE frame.

Gravity acts on the soft fingers (``gravity``); there is no ground and no object, so this
measures how well an actuation trajectory computed on the quasi-static model tracks on the FEM
hand (soft body, dynamics, own weight), as the paper's open-loop replay does.

On the CPU, ``workers`` > 1 splits the worlds into contiguous shares replayed by as many spawned
processes. The worlds are independent, but the solver's float32 arithmetic is not bitwise the same
in a model of another size: ~0.1 µm after a few frames (the tests), and over the study's 3000-step
replays per-trajectory tracking RMSEs of 24 worlds split in two differed from one process's by 0.02 mm
(median) and at most 0.48 mm, against RMSEs of 24–57 mm.
"""

from __future__ import annotations

import dataclasses
import logging
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from softact.config import require
from softact.errors import InputError

log = logging.getLogger(__name__)

FINITE_CHECK_EVERY = 20
"""Frames between the replay's checks for non-finite worlds (also checked after settling, frame 0, and at the last frame)."""


@dataclass(kw_only=True, frozen=True)
class FemReplayConfig:
    """Settings of the FEM replay."""

    device: str = "auto"
    """Warp device: 'auto' (``cuda:0`` when Warp sees a GPU, else 'cpu'), 'cpu' or 'cuda:N'."""
    follow_ee: bool = True
    """Move the kinematic hand base along the trajectory's EE poses (else keep the first pose)."""
    gravity: bool = True
    """Gravity on the soft fingers (−9.81 m/s² along world z)."""
    settle_time: float = 0.3
    """Longest settling at the first frame before the replay starts, s."""
    max_frames: int | None = None
    """Replay only the first frames of every trajectory (None = all; for CPU smoke runs)."""
    seeds: int | None = None
    """Replay only the trajectories of the first ``seeds`` retargeting seeds of every method (None = all;
    on a CPU, where the step cost grows with the worlds, one seed of every method and demo is 1/5 of the work)."""
    cell: float | None = None
    """FEM tet-grid edge length, m (None = the simulator's default 5.3 mm; 8 mm for CPU smoke runs)."""
    substeps: int | None = None
    """VBD substeps per 1 ms step (None = the simulator's validated default)."""
    joint_stiffness: float | None = None
    """Rotational stiffness of the FEM spine's joints, N·m/rad (None = the retargeting hand's). Set it to the
    physical 0.2 when the trajectories were planned on a quasi-static hand calibrated to the FEM finger
    (``configs/hand_fem_calibrated.yaml``: a stiffer planning model that bends as little as the soft body lets
    the FEM finger bend), so the replay keeps the physical springs."""
    workers: int = 1
    """Processes the worlds are split across on the CPU (Warp's CPU kernels run on one thread, so up to one per
    core; each worker builds its own model of its share of the worlds). Must be 1 on a GPU."""

    def __post_init__(self) -> None:
        require(self.device == "auto" or self.device == "cpu" or self.device.startswith("cuda"), "fem.device",
                f"expected 'auto', 'cpu' or 'cuda:N', got {self.device!r}")
        require(self.settle_time >= 0, "fem.settle_time", f"must be >= 0 s, got {self.settle_time}")
        require(self.max_frames is None or self.max_frames >= 1, "fem.max_frames", f"must be >= 1, got {self.max_frames}")
        require(self.seeds is None or self.seeds >= 1, "fem.seeds", f"must be >= 1, got {self.seeds}")
        require(self.cell is None or self.cell > 0, "fem.cell", f"must be > 0 m, got {self.cell}")
        require(self.substeps is None or self.substeps >= 1, "fem.substeps", f"must be >= 1, got {self.substeps}")
        require(self.joint_stiffness is None or self.joint_stiffness > 0, "fem.joint_stiffness",
                f"must be > 0 N·m/rad, got {self.joint_stiffness}")
        require(self.workers >= 1, "fem.workers", f"must be >= 1, got {self.workers}")
        require(self.workers == 1 or not self.device.startswith("cuda"), "fem.workers",
                f"splits the worlds across CPU processes; use 1 with device {self.device!r}")


def fem_hand_config(hand: dict[str, Any], cfg: FemReplayConfig) -> Any:
    """The :class:`softact.sim.HandSimConfig` of a spine hand description (``hand`` key of a retarget file).

    Raises:
        InputError: A description that is not of a spine hand.
    """
    from softact.config import config_from_dict
    from softact.hands.spine import SpineHandConfig
    from softact.sim.config import FingerConfig, HandSimConfig, SolverConfig

    fields = {f.name for f in dataclasses.fields(SpineHandConfig)}
    model = hand.get("model", "QuasiStaticSpineHand")
    if model != "QuasiStaticSpineHand":
        raise InputError(f"hand: the FEM replay rebuilds spine hands only, got model {model!r}")
    spine = config_from_dict(SpineHandConfig, {k: v for k, v in hand.items() if k in fields}, source="hand")
    finger = FingerConfig(num_capsules=spine.num_capsules, capsule_length=spine.capsule_length, tip_offset=spine.tip_offset,
                          joint_stiffness=spine.joint_stiffness if cfg.joint_stiffness is None else cfg.joint_stiffness,
                          torque_limit=spine.torque_limit)
    if cfg.cell is not None:
        finger = dataclasses.replace(finger, cell=cfg.cell)
    solver = SolverConfig() if cfg.substeps is None else SolverConfig(substeps=cfg.substeps)
    return HandSimConfig(num_fingers=spine.num_fingers, base_radius=spine.base_radius, finger=finger, solver=solver,
                         gravity=(0.0, 0.0, -9.81) if cfg.gravity else (0.0, 0.0, 0.0), ground=False, objects=())


def resolve_warp_device(name: str) -> str:
    """'auto' → ``cuda:0`` when Warp sees a CUDA device, else 'cpu'.

    Raises:
        InputError: An explicit CUDA device that Warp does not see.
    """
    from softact.sim.warp_setup import init_warp

    init_warp()
    import warp as wp

    cuda = wp.get_cuda_device_count()
    if name == "auto":
        return "cuda:0" if cuda > 0 else "cpu"
    if name.startswith("cuda") and cuda == 0:
        raise InputError(f"fem.device: {name!r} requested but Warp sees no CUDA device")
    return name


def _lerp_pose(a: np.ndarray, b: np.ndarray, u: float) -> tuple[np.ndarray, np.ndarray]:
    """Position and (x, y, z, w) quaternion between poses ``a``, ``b`` ``(W, 7)`` (w, x, y, z) at ``u``."""
    p = (1 - u) * a[:, :3] + u * b[:, :3]
    qa, qb = a[:, 3:], b[:, 3:]
    qb = np.where(np.sum(qa * qb, axis=1, keepdims=True) < 0, -qb, qb)
    q = (1 - u) * qa + u * qb
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    return p, np.concatenate([q[:, 1:], q[:, :1]], axis=1)


def replay_fem(actuation: list[np.ndarray], ee_pose: list[np.ndarray], fps: float, hand: dict[str, Any],
               cfg: FemReplayConfig) -> tuple[list[np.ndarray], dict[str, Any]]:
    """Replay every trajectory open loop, one world each, and return the fingertips they reach.

    Args:
        actuation: Per trajectory ``(T_k, N_f, A)`` commands, N·m.
        ee_pose: Per trajectory ``(T_k, 7)`` EE poses in the world (w, x, y, z quaternions).
        fps: Frame rate shared by all trajectories, 1/s.
        hand: The spine hand description they were retargeted for.
        cfg: Replay settings.

    Returns:
        Per trajectory ``(T'_k, N_f, 3)`` fingertips in the EE frame (``T'_k = min(T_k, max_frames)``),
        and facts about the run (device, worlds, steps, wall time, ``diverged``: the indices of the
        trajectories whose world became non-finite — their fingertips are NaN from then on; the
        worlds are independent, so the others are unaffected).

    Raises:
        InputError: Empty input, mismatched lengths or hand layouts, or ``workers`` > 1 on a GPU.
        RuntimeError: Every world diverged.
    """
    if not actuation or len(actuation) != len(ee_pose):
        raise InputError(f"FEM replay: expected as many EE pose trajectories as actuation ones, got {len(actuation)} and {len(ee_pose)}")
    hcfg = fem_hand_config(hand, cfg)
    shape = (hcfg.num_fingers, hcfg.finger.actuation_dim)
    for k, (a, e) in enumerate(zip(actuation, ee_pose)):
        if a.ndim != 3 or a.shape[1:] != shape or e.shape != (a.shape[0], 7):
            raise InputError(f"FEM replay: trajectory {k}: actuation {a.shape} / ee_pose {e.shape} do not fit the hand's (T, {shape[0]}, {shape[1]}) / (T, 7)")
    device = resolve_warp_device(cfg.device)
    workers = min(cfg.workers, len(actuation))
    if workers > 1 and device != "cpu":
        raise InputError(f"fem.workers: {cfg.workers} worker processes split the worlds on the CPU only, not on {device}")
    t0 = time.perf_counter()
    if workers == 1:
        tips, info = _replay_share(actuation, ee_pose, fps, hcfg, cfg, device, 0)
    else:
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor

        bounds = np.linspace(0, len(actuation), workers + 1).round().astype(int)
        shares = [(int(a), int(b)) for a, b in zip(bounds[:-1], bounds[1:])]
        log.info("FEM replay: %d worlds split across %d CPU processes: %s", len(actuation), workers, shares)
        with ProcessPoolExecutor(max_workers=workers, mp_context=multiprocessing.get_context("spawn")) as pool:
            futures = [pool.submit(_replay_share, actuation[a:b], ee_pose[a:b], fps, hcfg, cfg, device, i) for i, (a, b) in enumerate(shares)]
            parts = [f.result() for f in futures]
        tips = [t for part, _ in parts for t in part]
        infos = [i for _, i in parts]
        diverged = [a + k for (a, _), i in zip(shares, infos) for k in i["diverged"]]
        at = {a + int(k): f for (a, _), i in zip(shares, infos) for k, f in i["diverged_at_frame"].items()}
        run_s = max(i["replay_s"] for i in infos)
        info = {**infos[0], "worlds": len(actuation), "frames": max(i["frames"] for i in infos), "diverged": diverged,
                "diverged_at_frame": at, "build_s": max(i["build_s"] for i in infos), "replay_s": run_s,
                "ms_per_step": 1e3 * run_s / max(infos[0]["steps"], 1), "workers": [{"worlds": b - a, **{k: i[k] for k in
                ("build_s", "replay_s", "ms_per_step")}} for (a, b), i in zip(shares, infos)]}
    info["wall_s"] = time.perf_counter() - t0
    if len(info["diverged"]) == len(actuation):
        raise RuntimeError(f"FEM replay: every one of the {len(actuation)} worlds diverged (non-finite state)")
    if info["diverged"]:
        log.warning("FEM replay: %d of %d worlds diverged (non-finite state): trajectories %s", len(info["diverged"]),
                    len(actuation), info["diverged"])
    log.info("FEM replay: %d worlds x %d frames on %s: %.1f s (%.1f ms per step)", len(actuation), info["frames"], device,
             info["replay_s"], info["ms_per_step"])
    return tips, info


def _replay_share(actuation: list[np.ndarray], ee_pose: list[np.ndarray], fps: float, hcfg: Any,
                  cfg: FemReplayConfig, device: str, position: int) -> tuple[list[np.ndarray], dict[str, Any]]:
    """The replay of one process's worlds (all of them when ``workers`` is 1) on the hand ``hcfg``
    (:func:`fem_hand_config`); inputs checked by :func:`replay_fem`.

    ``position`` is the worker's index (its progress bar's line). The same returns as :func:`replay_fem`,
    without raising when every world diverged.
    """
    from softact.sim.simulator import HandSimBuilder

    shape = (hcfg.num_fingers, hcfg.finger.actuation_dim)
    lengths = [a.shape[0] if cfg.max_frames is None else min(a.shape[0], cfg.max_frames) for a in actuation]
    w, t_max = len(actuation), max(lengths)
    act = np.stack([np.concatenate([a[:n], np.repeat(a[n - 1 : n], t_max - n, axis=0)]) for a, n in zip(actuation, lengths)])
    ee = np.stack([np.concatenate([e[:n], np.repeat(e[n - 1 : n], t_max - n, axis=0)]) for e, n in zip(ee_pose, lengths)])
    if not cfg.follow_ee:
        ee = np.repeat(ee[:, :1], t_max, axis=1)
    t0 = time.perf_counter()
    sim = HandSimBuilder(hcfg, num_worlds=w).finalize(device=device)
    build_s = time.perf_counter() - t0
    dt = hcfg.solver.dt
    tips = np.zeros((w, t_max, *shape[:1], 3))
    p, q = _lerp_pose(ee[:, 0], ee[:, 0], 0.0)
    sim.set_ee_pose(p, q, teleport=True)  # the whole hand to the first pose (moving only its base strains it)
    sim.set_actuation(act[:, 0])
    t1 = time.perf_counter()
    settled = sim.settle(max_time=cfg.settle_time, kinetic_damping=True) if cfg.settle_time > 0 else 0.0
    tips[:, 0] = sim.fingertip_positions_ee()
    steps = 0
    diverged_at = np.full(w, -1)
    bad = ~sim.finite_worlds()
    diverged_at[bad] = 0
    tips[bad, 0] = np.nan
    if bad.any():
        log.warning("FEM replay: world(s) %s non-finite after settling at the first frame", np.flatnonzero(bad).tolist())
    from tqdm import tqdm

    for t in tqdm(range(1, t_max), desc=f"FEM replay ({w} worlds, {device})", unit="frame", disable=t_max < 10, position=position):
        n = round((t + 1) / (fps * dt)) - round(t / (fps * dt))
        sim.set_actuation(act[:, t])
        for s in range(max(n, 1)):
            if cfg.follow_ee:
                sim.set_ee_pose(*_lerp_pose(ee[:, t - 1], ee[:, t], (s + 1) / max(n, 1)))
            sim.step(1)
            steps += 1
        tips[:, t] = sim.fingertip_positions_ee()
        if t % FINITE_CHECK_EVERY == 0 or t == t_max - 1:
            bad = ~sim.finite_worlds()
            new = np.flatnonzero(bad & (diverged_at < 0))
            diverged_at[new] = t
            tips[bad, t] = np.nan
            if len(new):
                log.warning("FEM replay: world(s) %s non-finite by frame %d", new.tolist(), t)
    run_s = time.perf_counter() - t1
    for k in np.flatnonzero(diverged_at >= 0):  # NaN from the check that found it on (frames between checks included)
        tips[k, diverged_at[k]:] = np.nan
    finite = sim.finite_worlds() & np.all(np.isfinite(tips), axis=(1, 2, 3))
    diverged = [int(k) for k in np.flatnonzero(~finite)]
    info = {"device": device, "worlds": w, "frames": t_max, "steps": steps, "settle_time_s": float(settled), "diverged": diverged,
            "diverged_at_frame": {int(k): int(diverged_at[k]) for k in diverged if diverged_at[k] >= 0}, "checked_after_settle": True,
            "build_s": build_s, "replay_s": run_s, "ms_per_step": 1e3 * run_s / max(steps, 1),
            "config": {"cell": hcfg.finger.cell, "substeps": hcfg.solver.substeps, "gravity": list(hcfg.gravity),
                       "follow_ee": cfg.follow_ee, "joint_stiffness": hcfg.finger.joint_stiffness}}
    return [tips[k, :n] for k, n in enumerate(lengths)], info
