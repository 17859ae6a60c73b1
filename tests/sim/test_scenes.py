"""Scenes: the ``softact simulate`` command, friction holding a grasped sphere, and stability."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

pytest.importorskip("newton")

from softact.cli import main  # noqa: E402
from softact.sim.config import FingerConfig  # noqa: E402
from softact.sim.scenes import builtin_scene, run_scene, scripted_inputs  # noqa: E402
from softact.sim.simulator import HandSimBuilder  # noqa: E402


def test_script_ramps_torque_and_lifts() -> None:
    """The scripted torque ramps linearly to close_torque and the EE rises by lift_height."""
    scene = builtin_scene("grasp")
    tau, pos = scripted_inputs(scene, scene.close_time / 2)
    assert np.allclose(tau[:, 0::2], scene.close_torque / 2) and np.all(tau[:, 1::2] == 0)
    _, end = scripted_inputs(scene, scene.duration)
    assert end[2] == pytest.approx(scene.hand.ee_position[2] + scene.lift_height)


def test_simulate_cli_writes_outputs(tmp_path) -> None:
    """A short coarse curl writes the GIF, the final PNG, observations and the config."""
    code = main(["simulate", "--scene", "curl", "--duration", "0.03", "--fps", "100", "--device", "cpu",
                 "--set", "hand.finger.cell=0.008", "--set", "hand.num_fingers=2", "--out", str(tmp_path)])
    assert code == 0
    for name in ("animation.gif", "final.png", "observations.npz", "config.json"):
        assert (tmp_path / name).stat().st_size > 0
    obs = np.load(tmp_path / "observations.npz")
    assert obs["fingertips"].shape == (4, 2, 3) and np.all(np.isfinite(obs["particles"]))


def test_simulate_cli_rejects_unknown_scene(capsys) -> None:
    """An unknown scene name is a clean input error listing the choices."""
    assert main(["simulate", "--scene", "juggle", "--device", "cpu"]) == 2
    assert "curl, grasp, drop" in capsys.readouterr().err


@pytest.mark.slow
def test_friction_holds_grasped_sphere() -> None:
    """With friction 0.6 the closed hand lifts the sphere with the EE; with friction 0 it slips out."""
    scene = builtin_scene("grasp")
    coarse = dataclasses.replace(scene.hand, finger=dataclasses.replace(scene.hand.finger, cell=0.008))
    lifted = {}
    for mu in (0.6, 0.0):
        s = dataclasses.replace(scene, hand=dataclasses.replace(coarse, friction=mu))
        rec, _ = run_scene(s, device="cpu", fps=20, progress=False)
        lifted[mu] = rec.objects[-1, 0, 2] - rec.objects[0, 0, 2]
    assert lifted[0.6] > 0.75 * scene.lift_height
    assert lifted[0.0] < 0.25 * scene.lift_height


@pytest.mark.slow
def test_no_nan_over_two_seconds_of_random_actuation(rng) -> None:
    """Two simulated seconds of random torques (new draw every 50 ms, full range) stay finite and bounded."""
    cfg = dataclasses.replace(builtin_scene("curl").hand, finger=FingerConfig(cell=0.008))
    sim = HandSimBuilder(cfg).finalize(device="cpu")
    lim = cfg.finger.torque_limit
    for _ in range(40):
        sim.set_actuation(rng.uniform(-lim, lim, size=(cfg.num_fingers, cfg.actuation_dim)))
        sim.step(50)
        assert sim.is_finite()
    reach = cfg.base_radius + cfg.finger.length + 0.01
    offset = sim.observe().fingertip_pos[0] - np.array(cfg.ee_position)
    assert np.all(np.linalg.norm(offset, axis=-1) < reach)


@pytest.mark.parametrize("args", [["--fps", "nan"], ["--fps", "inf"], ["--fps", "0"], ["--duration", "nan"],
                                  ["--set", "lift_height=nan"], ["--set", "hand.ee_position=[0, 0, .nan]"]])
def test_simulate_cli_rejects_nan_and_writes_nothing(tmp_path, capsys, args) -> None:
    """NaN/inf/zero --fps, a NaN duration or a NaN scene field exit 2 with a message and leave no output folder."""
    out = tmp_path / "run"
    assert main(["simulate", "--scene", "curl", "--device", "cpu", "--out", str(out), *args]) == 2
    err = capsys.readouterr().err
    assert "error:" in err and "Traceback" not in err
    assert not out.exists()
