"""Tests of the ``softact make-demo`` and ``softact make-hand`` commands."""

from __future__ import annotations

import json

import numpy as np

from softact.cli import main
from softact.demo import load_demo
from softact.synth.hand import load_hand
from softact.synth.meshops import mesh_topology


def test_make_demo_command(tmp_path, capsys):
    """make-demo writes a valid demo, its config JSON and a preview PNG."""
    out = tmp_path / "d.npz"
    code = main(["make-demo", "tripod_pinch_sphere", "-o", str(out), "--hand", "small", "--fps", "30",
                 "--duration", "2", "--seed", "3", "--preview", str(tmp_path / "p.png")])
    assert code == 0
    demo = load_demo(out)
    assert demo.num_frames == 60 and int(demo.extras["seed"]) == 3
    cfg = json.loads((tmp_path / "d.json").read_text())
    assert cfg["task"] == "tripod_pinch_sphere" and cfg["seed"] == 3
    assert (tmp_path / "p.png").stat().st_size > 1000
    assert "60 frames" in capsys.readouterr().out


def test_make_demo_bad_task_leaves_no_file(tmp_path, capsys):
    """An unknown task exits with code 2, names the task, and writes nothing."""
    out = tmp_path / "d.npz"
    assert main(["make-demo", "juggle", "-o", str(out), "--hand", "small"]) == 2
    assert "juggle" in capsys.readouterr().err
    assert not out.exists() and list(tmp_path.iterdir()) == []


def test_make_demo_missing_hand_file(tmp_path, capsys):
    """A hand path that does not exist gives a clean error naming the file."""
    assert main(["make-demo", "power_grasp_cylinder", "-o", str(tmp_path / "d.npz"), "--hand", str(tmp_path / "nope.npz")]) == 2
    assert "nope.npz" in capsys.readouterr().err


def test_make_hand_command(tmp_path):
    """make-hand --preset small reproduces a watertight hand and records its config."""
    out = tmp_path / "h.npz"
    assert main(["make-hand", "--preset", "small", "-o", str(out)]) == 0
    hand = load_hand(out)
    assert mesh_topology(hand.vertices, hand.faces).is_watertight_sphere
    assert hand.num_vertices == 340
    meta = json.loads((tmp_path / "h.json").read_text())
    assert meta["topology"]["euler_characteristic"] == 2
    assert np.isclose(meta["config"]["finger_radius_scale"], 1.3)
