"""Built-in scenes of ``softact simulate``: a scripted hand (actuation and EE pose over time) plus objects.

A scene is a :class:`SceneConfig`: the hand and its objects, and a script — ramp every joint's
flexion torque ``τx`` to ``close_torque`` over ``close_time``, hold, then raise the EE by
``lift_height`` over ``lift_time`` starting at ``lift_start``. Built-ins:

- ``curl``: the hand hangs (fingers down) in free space and curls; no objects.
- ``grasp``: the hand surrounds a sphere resting on the ground, closes and lifts it.
- ``drop``: a box falls onto the ground under the open hand, then the hand closes on it.
"""

from __future__ import annotations

import dataclasses
import logging
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from softact.config import require
from softact.sim.config import MAX_SIM_LENGTH, HandSimConfig, ObjectConfig

log = logging.getLogger(__name__)

_DOWN = (1.0, 0.0, 0.0, 0.0)  # EE z pointing down (180° about x), quaternion (x, y, z, w)


@dataclass(kw_only=True, frozen=True)
class SceneConfig:
    """A scripted scene for :func:`run_scene`."""

    hand: HandSimConfig = field(default_factory=HandSimConfig)
    """The hand, its initial EE pose and the objects."""
    duration: float = 1.0
    """Simulated time, s."""
    close_torque: float = 0.02
    """Final flexion torque τx of every joint of every finger, N·m."""
    close_time: float = 0.3
    """Duration of the linear torque ramp from 0, s."""
    lift_start: float = 0.6
    """When the EE starts rising, s."""
    lift_height: float = 0.0
    """How far the EE rises, m (0: no lift)."""
    lift_time: float = 0.3
    """Duration of the lift, s."""

    def __post_init__(self) -> None:
        # ``x > 0`` comparisons, which NaN fails, and explicit finiteness: a NaN or inf time reaches
        # ``int(round(...))`` in run_scene otherwise.
        require(math.isfinite(self.duration) and self.duration > 0, "duration",
                f"must be a finite time > 0 s, got {self.duration}")
        for name in ("close_time", "lift_time"):
            value = getattr(self, name)
            require(math.isfinite(value) and value > 0, name, f"must be a finite time > 0 s, got {value}")
        require(math.isfinite(self.lift_start), "lift_start", f"must be a finite time, s, got {self.lift_start}")
        require(math.isfinite(self.lift_height), "lift_height", f"must be a finite length, m, got {self.lift_height}")
        require(abs(self.lift_height) <= MAX_SIM_LENGTH, "lift_height",
                f"must be within ±{MAX_SIM_LENGTH} m (a hand-scale length in metres; mm given?), got {self.lift_height}")
        require(abs(self.close_torque) <= self.hand.finger.torque_limit, "close_torque",
                f"must be within ±{self.hand.finger.torque_limit} N·m, got {self.close_torque}")


def builtin_scene(name: str) -> SceneConfig:
    """The built-in scene ``name`` (curl, grasp, drop).

    Raises:
        KeyError: Unknown name.
    """
    if name == "curl":
        return SceneConfig(hand=HandSimConfig(ee_position=(0.0, 0.0, 0.15), ee_quaternion=_DOWN), duration=0.6,
                           close_torque=0.03, close_time=0.3)
    if name == "grasp":
        sphere = ObjectConfig(kind="sphere", size=(0.02, 0.0, 0.0), position=(0.0, 0.0, 0.0205), density=500.0)
        return SceneConfig(hand=HandSimConfig(ee_position=(0.0, 0.0, 0.10), ee_quaternion=_DOWN, objects=(sphere,)),
                           duration=1.0, close_torque=0.03, close_time=0.25, lift_start=0.45, lift_height=0.04,
                           lift_time=0.35)
    if name == "drop":
        box = ObjectConfig(kind="box", size=(0.012, 0.012, 0.012), position=(0.0, 0.0, 0.05), density=500.0)
        return SceneConfig(hand=HandSimConfig(ee_position=(0.0, 0.0, 0.10), ee_quaternion=_DOWN, objects=(box,)),
                           duration=0.8, close_torque=0.03, close_time=0.3, lift_start=0.4, lift_time=0.3)
    raise KeyError(name)


@dataclass
class SceneRecord:
    """Frames recorded from world 0 (world frame, SI units)."""

    times: np.ndarray
    """``(F,)`` s."""
    particles: np.ndarray
    """``(F, P, 3)`` FEM node positions, m."""
    bodies: np.ndarray
    """``(F, B, 7)`` body poses (position, quaternion x y z w)."""
    fingertips: np.ndarray
    """``(F, N_f, 3)`` m."""
    objects: np.ndarray
    """``(F, O, 7)`` object poses."""


def scripted_inputs(scene: SceneConfig, t: float) -> tuple[np.ndarray, np.ndarray]:
    """Actuation ``(N_f, A)`` (N·m) and EE position ``(3,)`` (m) of the script at time ``t`` (s)."""
    h = scene.hand
    tau = np.zeros((h.num_fingers, h.actuation_dim))
    tau[:, 0::2] = scene.close_torque * min(1.0, t / scene.close_time)
    s = np.clip((t - scene.lift_start) / scene.lift_time, 0.0, 1.0)
    pos = np.array(h.ee_position) + np.array([0.0, 0.0, scene.lift_height * s])
    return tau, pos


def run_scene(scene: SceneConfig, device: str | None = None, fps: float = 25.0, progress: bool = True):
    """Simulate ``scene`` in one world, recording ``fps`` frames per simulated second.

    Returns:
        ``(SceneRecord, WorldLayout)``.

    Raises:
        InputError: A zero, negative, NaN or infinite ``fps``.
    """
    from tqdm import tqdm

    from softact.errors import InputError
    from softact.sim.simulator import HandSimBuilder

    if not (math.isfinite(fps) and fps > 0):
        raise InputError(f"fps: expected a finite number > 0 of frames per simulated second, got {fps}")
    sim = HandSimBuilder(scene.hand, num_worlds=1).finalize(device=device)
    dt = scene.hand.solver.dt
    n = int(round(scene.duration / dt))
    every = max(1, int(round(1.0 / (fps * dt))))
    times, parts, bodies, tips, objs = [], [], [], [], []
    quat = np.array(scene.hand.ee_quaternion)

    def record() -> None:
        times.append(sim.time)
        parts.append(sim.state_0.particle_q.numpy().copy())
        bodies.append(sim.state_0.body_q.numpy().copy())
        obs = sim.observe()
        tips.append(obs.fingertip_pos[0])
        objs.append(obs.object_pose[0])

    record()
    last_pos = np.array(scene.hand.ee_position)
    for i in tqdm(range(1, n + 1), desc="simulate", unit="ms", disable=not progress):
        tau, pos = scripted_inputs(scene, i * dt)
        sim.set_actuation(tau)
        if not np.allclose(pos, last_pos):
            sim.set_ee_pose(pos, quat)
            last_pos = pos
        sim.step(1)
        if i % every == 0 or i == n:
            if not sim.is_finite():
                raise RuntimeError(f"scene diverged (NaN) at t = {sim.time:.3f} s")
            record()
    return SceneRecord(np.array(times), np.array(parts), np.array(bodies), np.array(tips), np.array(objs)), sim.layout


def run_scene_to_folder(scene_name: str, duration: float | None, out: Path, fps: float, device: str | None,
                        overrides: list[str]) -> SceneRecord:
    """Body of ``softact simulate``: resolve the scene, run it, write GIF, PNG, NPZ and config JSON to ``out``.

    Args:
        scene_name: A built-in scene (``curl``, ``grasp``, ``drop``) or a YAML file of :class:`SceneConfig` values.
        duration: Simulated time, s (None: the scene's).
        out: Output folder (created).
        fps: Recorded frames per simulated second.
        device: Warp device (None: Warp's default).
        overrides: ``KEY=VALUE`` overrides of scene fields.

    Returns:
        The recorded observations.

    Raises:
        InputError: A missing scene file, an unknown scene name, a bad scene field, or a bad (zero,
            negative, NaN or infinite) duration or frame rate; nothing is written then.
    """
    from softact.config import config_from_dict, config_to_dict, load_config, merge_values, parse_overrides
    from softact.errors import InputError
    from softact.fileio import save_npz_atomic, write_json_atomic
    from softact.sim.render import render_animation, render_frame
    from softact.sim.warp_setup import init_warp

    path = Path(scene_name)
    if path.suffix in (".yaml", ".yml"):
        if not path.exists():
            raise InputError(f"--scene {scene_name}: file not found")
        scene = load_config(SceneConfig, path, overrides)
    else:
        try:
            base = builtin_scene(scene_name)
        except KeyError:
            raise InputError(f"--scene {scene_name!r}: expected curl, grasp, drop or a .yaml scene file") from None
        data = config_to_dict(base)
        if overrides:
            data = merge_values(data, parse_overrides(overrides))
        scene = config_from_dict(SceneConfig, data, source=f"scene {scene_name} + --set")
    if duration is not None:
        if not (math.isfinite(duration) and duration > 0):
            raise InputError(f"--duration: expected a finite positive time in seconds, got {duration}")
        scene = dataclasses.replace(scene, duration=duration)
    if not (math.isfinite(fps) and fps > 0):  # NaN-safe: NaN fails ``fps > 0``
        raise InputError(f"--fps: expected a finite number > 0 of frames per simulated second, got {fps}")
    init_warp()
    rec, layout = run_scene(scene, device=device, fps=fps)
    # Outputs only after a successful run, the config last: a folder with config.json is a complete one.
    out.mkdir(parents=True, exist_ok=True)
    save_npz_atomic(out / "observations.npz", dataclasses.asdict(rec))
    render_frame(rec, layout, scene.hand, -1, out / "final.png")
    render_animation(rec, layout, scene.hand, out / "animation.gif", fps=fps)
    write_json_atomic(out / "config.json", {"scene": scene_name, "config": config_to_dict(scene), "device": device,
                                            "fps": fps})
    log.info("wrote %s/{animation.gif,final.png,observations.npz,config.json}", out)
    return rec
