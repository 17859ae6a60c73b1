"""Library side of ``softact retarget`` (the command module only parses arguments)."""

from __future__ import annotations

import logging
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from softact.config import config_from_dict, config_to_dict, load_config, merge_values, parse_overrides
from softact.demo import load_demo
from softact.errors import InputError
from softact.hands.base import SoftHandModel
from softact.hands.spine import QuasiStaticSpineHand
from softact.retarget.config import RetargetConfig
from softact.retarget.pipeline import RetargetTimings, retarget
from softact.retarget.report import plot_tracking, summary
from softact.retarget.result import RetargetResult

log = logging.getLogger(__name__)


def default_output(demo: str | Path) -> Path:
    """``<dir>/<name>.retarget.npz`` next to the demo."""
    p = Path(demo)
    return p.with_name(f"{p.stem}.retarget.npz")


def build_hand(kind: str, cfg: RetargetConfig, *, sim_overrides: Sequence[str] = (), sim_device: str | None = None) -> SoftHandModel:
    """The robot hand model named on the command line.

    Args:
        kind: ``quasi-static`` or ``sim``.
        cfg: The retarget config; ``cfg.hand`` gives the spine geometry, stiffness and limits of either model.
        sim_overrides: ``KEY=VALUE`` settings of the FEM hand's :class:`softact.sim.config.HandSimConfig` on top of
            that spine (e.g. ``finger.cell=0.008``, ``solver.substeps=3``); only with ``kind = sim``.
        sim_device: Warp device of the FEM hand (None: the simulator's default); only with ``kind = sim``.

    Raises:
        InputError: An unknown ``kind``, or FEM settings given for the quasi-static hand.
    """
    if kind == "quasi-static":
        if sim_overrides or sim_device is not None:
            raise InputError("--sim-set / --sim-device: settings of the FEM hand; add --hand sim to use it")
        return QuasiStaticSpineHand(cfg.hand)
    if kind == "sim":
        import dataclasses

        from softact.sim.config import FingerConfig, HandSimConfig
        from softact.sim.hand_model import SimSoftHand

        h = cfg.hand
        finger = dataclasses.replace(
            FingerConfig(), num_capsules=h.num_capsules, capsule_length=h.capsule_length, tip_offset=h.tip_offset,
            joint_stiffness=h.joint_stiffness, torque_limit=h.torque_limit,
            length=h.num_capsules * h.capsule_length + h.tip_offset,
        )
        sim_cfg = HandSimConfig(num_fingers=h.num_fingers, base_radius=h.base_radius, finger=finger)
        if sim_overrides:
            data = merge_values(config_to_dict(sim_cfg), parse_overrides(sim_overrides))
            sim_cfg = config_from_dict(HandSimConfig, data, source="--sim-set")
        log.warning("--hand sim: every tracking update settles the FEM hand; expect minutes per second of demo on a CPU")
        return SimSoftHand(sim_cfg, device=sim_device)
    raise InputError(f"--hand: expected 'quasi-static' or 'sim', got {kind!r}")


@dataclass(frozen=True, eq=False)
class RetargetRun:
    """What one :func:`run_retarget` call produced (the command prints :meth:`report`)."""

    result: RetargetResult
    """The retargeted trajectory (as written to ``output``)."""
    output: Path
    """The ``softact-retarget/1`` file written."""
    plot: Path | None
    """The PNG written, if one was asked for."""
    timings: RetargetTimings
    """Wall-clock seconds per stage."""
    duration: float
    """Length of the demo, s."""
    num_frames: int
    """Frames of the demo."""

    def report(self) -> str:
        """The summary table, the timing line and the files written, as printed by ``softact retarget``."""
        tm = self.timings
        lines = [
            summary(self.result),
            f"time: stage 1 {1e3 * (tm.surface + tm.stage1):.1f} ms, stage 2 {1e3 * tm.stage2:.1f} ms "
            f"({1e3 * tm.stage2 / self.num_frames:.3f} ms/frame), {self.duration / tm.total:.0f}x real time "
            "(the first call in a process, including ~0.3 s of loading compiled kernels; "
            "steady state: benchmarks/bench_retarget.py)",
            f"wrote {self.output}",
        ]
        if self.plot is not None:
            lines.append(f"wrote {self.plot}")
        return "\n".join(lines)


def run_retarget(
    *, demo: str, output: str | None, method: str | None, config: str | None, overrides: list[str],
    hand: str, plot: str | None, sim_overrides: Sequence[str] = (), sim_device: str | None = None,
) -> RetargetRun:
    """Load, retarget, write the output (and plot) atomically; return what was done (nothing printed).

    Raises:
        InputError: A bad demo, config, override or hand name (the message names it).
    """
    extra = list(overrides) + ([f"method={method}"] if method else [])
    cfg = load_config(RetargetConfig, config, extra)
    d = load_demo(demo)
    model = build_hand(hand, cfg, sim_overrides=sim_overrides, sim_device=sim_device)
    timings: list[RetargetTimings] = []
    result = retarget(d, model, cfg, demo_path=str(demo), timings=timings)
    out = Path(output) if output else default_output(demo)
    result.save(out)
    plot_path = plot_tracking(result, plot) if plot else None
    return RetargetRun(result=result, output=out, plot=plot_path, timings=timings[0], duration=d.duration, num_frames=d.num_frames)
