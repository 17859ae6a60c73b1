"""End to end: demo file → `softact retarget` → softact-retarget/1 file."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from softact.cli import main
from softact.demo import save_demo
from softact.retarget import RetargetConfig, load_result, retarget
from tests.meshes import tiny_demo


def test_cli_writes_result_and_plot(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """The command prints loads/allocation/mapping/RMSE and writes the output and plot."""
    demo_path = save_demo(tiny_demo(), tmp_path / "tiny.npz")
    assert main(["retarget", str(demo_path), "--plot", str(tmp_path / "p.png")]) == 0
    text = capsys.readouterr().out
    for word in ("load F_r", "robot fingers n_r", "RMSE (mm)", "thumb"):
        assert word in text
    res = load_result(tmp_path / "tiny.retarget.npz")
    assert res.fingertip_actual.shape == (12, 3, 3) and res.actuation.shape == (12, 3, 14)
    assert res.config["method"] == "softact"
    assert (tmp_path / "p.png").stat().st_size > 10_000


def test_softact_vs_kinematic() -> None:
    """The allocation is the brute-force min-max one for the result's own loads (the 3 most loaded fingers here); kinematic has no refinement."""
    import itertools

    from softact.retarget.allocation import max_share

    demo = tiny_demo()
    soft = retarget(demo, config=RetargetConfig())
    kin = retarget(demo, config=RetargetConfig(method="kinematic"))
    loads = soft.finger_loads
    loaded = int(np.count_nonzero(loads))
    candidates = [np.array(c) for c in itertools.product(range(4), repeat=5) if sum(c) == 3
                  and (np.count_nonzero(c) == min(3, loaded)) and all(c[i] == 0 or loads[i] > 0 for i in range(5))]
    best = min(max_share(loads, c) for c in candidates)  # served fingers among the loaded ones, as many as possible
    assert soft.finger_allocation.sum() == 3 and max_share(loads, soft.finger_allocation) == pytest.approx(best, rel=1e-12)
    np.testing.assert_array_equal(soft.finger_allocation, (loads >= np.sort(loads)[-3]).astype(int))
    assert np.abs(kin.refinement).max() == 0.0
    assert np.abs(soft.refinement).max() > 0.0
    # Frames without contacts have no refinement; the adjustment stays within δ_max.
    first_contact = int(demo.contact_frame.min())
    assert np.abs(soft.refinement[:first_contact]).max() == 0.0
    assert np.linalg.norm(soft.refinement, axis=-1).max() <= 0.015 + 1e-12
    # Each method's reference is its own alignment applied to the human fingertips of its own
    # mapping (plus the base spacing of robot fingers sharing a human finger); kinematic has no
    # refinement, so its target is that reference.
    from softact.hands import QuasiStaticSpineHand
    from softact.retarget.pipeline import shared_finger_offsets
    from softact.retarget.stage1 import fingertip_envelopes

    env = fingertip_envelopes(demo)
    hand = QuasiStaticSpineHand(RetargetConfig().hand)
    for res in (soft, kin):
        mapped = res.alignment_scale * env[:, res.finger_mapping] @ res.alignment_rotation.T + res.alignment_translation
        np.testing.assert_allclose(res.fingertip_reference, mapped + shared_finger_offsets(hand, res.finger_mapping), atol=1e-12)
    np.testing.assert_array_equal(kin.fingertip_target, kin.fingertip_reference)
    assert len(set(kin.finger_mapping.tolist())) == 3  # kinematic: distinct human fingers


def test_deterministic(tmp_path: Path) -> None:
    """Same demo and seed give identical outputs."""
    demo = tiny_demo()
    a = retarget(demo)
    b = retarget(demo)
    np.testing.assert_array_equal(a.actuation, b.actuation)


def test_ee_pose_scales_about_envelope_centre() -> None:
    """World targets are the human fingertips scaled by s about the envelope centre."""
    from softact.geometry import quat_to_matrix
    from softact.retarget.stage1 import fingertip_envelopes

    demo = tiny_demo()
    res = retarget(demo)
    rot = quat_to_matrix(res.ee_pose[:, 3:])
    world_ref = np.einsum("tij,tnj->tni", rot, res.fingertip_reference) + res.ee_pose[:, None, :3]
    env = fingertip_envelopes(demo)
    centre = env.reshape(-1, 3).mean(0)
    rot_w = quat_to_matrix(demo.wrist_pose[:, 3:])
    expect = demo.wrist_pose[:, None, :3] + np.einsum(
        "tij,tnj->tni", rot_w, centre + res.alignment_scale * (env[:, res.finger_mapping] - centre)
    )
    np.testing.assert_allclose(world_ref, expect, atol=1e-12)


def test_small_hand_demo_end_to_end(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """A make-demo power grasp on the small hand retargets end to end through the CLI."""
    from softact.synth import make_demo

    demo = make_demo("power_grasp_cylinder", hand="small", fps=30.0, duration=1.0, seed=0)
    path = save_demo(demo, tmp_path / "small.npz")
    out = tmp_path / "small.retarget.npz"
    assert main(["retarget", str(path), "-o", str(out)]) == 0
    res = load_result(out)
    assert res.num_frames == demo.num_frames
    # The power grasp loads the thumb and the fingers; the thumb is always served.
    assert res.finger_loads[0] > 0 and res.finger_allocation[0] >= 1
    assert set(res.finger_mapping.tolist()) <= set(np.flatnonzero(res.finger_allocation).tolist())
    # Stage 2 moves targets toward contacts only while there are contacts.
    has_contact = np.isin(np.arange(demo.num_frames), demo.contact_frame)
    assert np.all(np.abs(res.refinement[~has_contact]) == 0.0)
    assert np.linalg.norm(res.refinement[has_contact], axis=-1).max() > 1e-3
    assert np.all(np.isfinite(res.actuation))
    lo, hi = -0.05, 0.05
    assert res.actuation.min() >= lo - 1e-12 and res.actuation.max() <= hi + 1e-12
    assert "RMSE" in capsys.readouterr().out


def test_cli_rejects_a_geodesic_frame_outside_the_demo(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """stage1.geodesic_frame past the demo's last frame exits 2 with a message naming the field, no traceback."""
    demo_path = save_demo(tiny_demo(), tmp_path / "tiny.npz")
    assert main(["retarget", str(demo_path), "--set", "stage1.geodesic_frame=99"]) == 2
    err = capsys.readouterr().err
    assert "stage1.geodesic_frame" in err and "[0, 11]" in err and "got 99" in err
    assert not (tmp_path / "tiny.retarget.npz").exists()


def test_library_run_prints_nothing_and_returns_the_report(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """softact.retarget.cli.run_retarget writes the file and returns the summary; only the command prints it."""
    from softact.retarget.cli import run_retarget

    demo_path = save_demo(tiny_demo(), tmp_path / "tiny.npz")
    done = run_retarget(demo=str(demo_path), output=None, method=None, config=None, overrides=[], hand="quasi-static", plot=None)
    assert capsys.readouterr().out == ""
    assert done.output == tmp_path / "tiny.retarget.npz" and done.output.exists() and done.plot is None
    text = done.report()
    assert "robot fingers n_r" in text and f"wrote {done.output}" in text and "ms/frame" in text
    np.testing.assert_array_equal(load_result(done.output).actuation, done.result.actuation)


def test_plots_leave_the_matplotlib_backend_alone(tmp_path: Path) -> None:
    """plot_tracking and the demo preview render without a display, without pyplot and without switching the chosen backend."""
    import os
    import subprocess
    import sys

    code = (
        "import sys, matplotlib\n"
        "matplotlib.use('svg')\n"
        "from softact.retarget import retarget\n"
        "from softact.retarget.report import plot_tracking\n"
        "from softact.synth.preview import render_frame\n"
        "from tests.meshes import tiny_demo\n"
        "d = tiny_demo()\n"
        f"plot_tracking(retarget(d), {str(tmp_path / 'a.png')!r})\n"
        f"render_frame(d, 5, {str(tmp_path / 'b.png')!r})\n"
        "assert matplotlib.get_backend() == 'svg', matplotlib.get_backend()\n"
        "assert 'matplotlib.pyplot' not in sys.modules\n"
    )
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "MPLBACKEND", "WAYLAND_DISPLAY")}
    env["OMP_NUM_THREADS"] = "1"
    root = Path(__file__).resolve().parents[2]
    proc = subprocess.run([sys.executable, "-c", code], cwd=root, env=env, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr[-2000:]
    for name in ("a.png", "b.png"):
        assert (tmp_path / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
