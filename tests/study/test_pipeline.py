"""`softact pipeline`: stages end to end on a tiny demo, resume after interruption, redo on config change."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from softact.cli import main
from softact.config import load_config
from softact.demo import save_demo
from softact.hands.spine import QuasiStaticSpineHand
from softact.policy.config import DiffusionTrainConfig, TrainConfig
from softact.study.pipeline import Pipeline, PipelineConfig, PlantOfHands
from softact.study.stages import MARKER, STAGE_FILE, StageRunner
from softact.synth.virtual_demo import make_demo

REPO = Path(__file__).resolve().parents[2]
TINY = ["methods=[softact,kinematic]", "seeds=2", "augment.copies=1", "diffusion.policy.down_dims=[88]",
        "diffusion.policy.diffusion_step_embed_dim=16", "diffusion.train.epochs=1", "policy_steps=null", "eval_hands=1", "eval_steps=2"]


@pytest.fixture(scope="module")
def pinch(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A 2 s, 12 fps tripod pinch by the small hand (24 frames)."""
    return save_demo(make_demo("tripod_pinch_sphere", hand="small", fps=12, duration=2.0), tmp_path_factory.mktemp("demo") / "pinch.npz")


def test_presets_load_and_validate() -> None:
    """Both presets are valid PipelineConfigs with at least 5 seeds; bad values name the field."""
    quick = load_config(PipelineConfig, REPO / "configs" / "pipeline_quick.yaml")
    full = load_config(PipelineConfig, REPO / "configs" / "pipeline_full.yaml")
    assert quick.seeds >= 5 and full.seeds >= 5 and full.replay == "fem"
    assert full.diffusion.policy.down_dims == (256, 512, 1024) and full.diffusion.train.epochs == 3000
    with pytest.raises(ValueError, match="policy_seeds"):
        PipelineConfig(seeds=2, policy_seeds=3)
    assert quick.policy_steps is not None and quick.diffusion.train.max_steps == quick.policy_steps
    assert quick.diffusion.policy.prediction_type == "sample" and full.diffusion.policy.prediction_type == "epsilon"
    assert full.policy_steps is None and full.diffusion.train.max_steps is None


def test_policy_steps_sets_the_step_budget() -> None:
    """policy_steps fixes max_steps and the schedule length and raises epochs; conflicting values name the field."""
    train = TrainConfig(epochs=5, warmup_steps=10)
    cfg = PipelineConfig(policy_steps=120, diffusion=DiffusionTrainConfig(train=train))
    t = cfg.diffusion.train
    assert (t.max_steps, t.schedule_steps, t.epochs, t.warmup_steps) == (120, 120, 120, 10)
    assert PipelineConfig(diffusion=DiffusionTrainConfig(train=train)).diffusion.train.max_steps is None
    with pytest.raises(ValueError, match="max_steps"):
        PipelineConfig(policy_steps=120, diffusion=DiffusionTrainConfig(train=TrainConfig(warmup_steps=10, max_steps=50)))
    with pytest.raises(ValueError, match="warmup_steps"):
        PipelineConfig(policy_steps=120, diffusion=DiffusionTrainConfig(train=TrainConfig(warmup_steps=120)))
    with pytest.raises(ValueError, match="policy_steps"):
        PipelineConfig(policy_steps=0)


def test_train_config_holds_no_demo_out() -> None:
    """Policies train on every demo (val_fraction 0) since the eval stage rolls them out on every demo."""
    from types import SimpleNamespace

    cfg = PipelineConfig()
    assert cfg.diffusion.train.val_fraction > 0  # the library default holds episodes out
    tcfg = Pipeline.train_config(SimpleNamespace(cfg=cfg), 1)  # type: ignore[arg-type]  # uses only .cfg
    assert tcfg.train.val_fraction == 0.0 and tcfg.train.seed == cfg.diffusion.train.seed + 1 and tcfg.augment.copies == 0


def test_training_episodes_observe_contact_resolved_fingertips(pinch: Path, tmp_path: Path) -> None:
    """With observe_contacts the training fingertips are the pad centres the rollout plant reports, not the free-space ones."""
    over = TINY + ["methods=[kinematic]", "seeds=1"]
    cfg = load_config(PipelineConfig, REPO / "configs" / "pipeline_quick.yaml", over)
    assert cfg.observe_contacts
    pipe = Pipeline([pinch], cfg, tmp_path / "run")
    pipe.run(("retarget", "dataset"))
    eps, _ = pipe.episodes("kinematic", 0)
    free, _ = Pipeline([pinch], load_config(PipelineConfig, REPO / "configs" / "pipeline_quick.yaml",
                                            over + ["observe_contacts=false"]), tmp_path / "run").episodes("kinematic", 0)
    assert [e.name for e in eps] == ["pinch", "pinch#aug0"]
    src = eps[0]
    plant = PlantOfHands([QuasiStaticSpineHand(cfg.retarget.hand)], pad_radius=cfg.retarget.stage2.pad_radius,
                         scenes=[(pipe.inputs[0].scene, src.ee_pose)], contact=cfg.contact)
    plant.reset(src.actuation[:1])  # as in evaluate(): reset, then one step per frame (the first step is frame 0)
    tips = [plant.step(src.actuation[t : t + 1])[0] for t in range(len(src.actuation))]
    np.testing.assert_allclose(src.fingertip_actual, np.array(tips), atol=1e-9)
    moved = [np.max(np.linalg.norm(a.fingertip_actual - b.fingertip_actual, axis=-1)) for a, b in zip(eps, free)]
    assert all(m > 1e-4 for m in moved), moved  # the pinch touches the sphere in both episodes
    aug = eps[1]
    assert aug.fingertip_actual.shape == free[1].fingertip_actual.shape and np.isfinite(aug.fingertip_actual).all()


def test_stage_runner_markers_and_resume(tmp_path: Path) -> None:
    """A completed stage is skipped; an interrupted one resumes; a changed spec is redone from an empty folder."""
    runner = StageRunner()
    calls: list[bool] = []

    def failing(folder: Path, resume: bool) -> dict:
        calls.append(resume)
        (folder / "partial.txt").write_text("x")
        raise RuntimeError("interrupted")

    with pytest.raises(RuntimeError):
        runner.run("s", tmp_path / "s", {"a": 1}, failing)
    assert (tmp_path / "s" / STAGE_FILE).is_file() and not (tmp_path / "s" / MARKER).exists()

    def body(folder: Path, resume: bool) -> dict:
        calls.append(resume)
        return {"partial_kept": (folder / "partial.txt").exists()}

    result, h = runner.run("s", tmp_path / "s", {"a": 1}, body)
    assert calls == [False, True] and result == {"partial_kept": True}
    again, h2 = runner.run("s", tmp_path / "s", {"a": 1}, body)
    assert h2 == h and again == result and calls == [False, True] and runner.records[-1].ran is False
    changed, _ = runner.run("s", tmp_path / "s", {"a": 2}, body)
    assert changed == {"partial_kept": False} and calls[-1] is False


def test_stage_cpu_time_counts_child_processes(tmp_path: Path) -> None:
    """A stage whose work runs in a child process records that child's CPU time in its marker."""
    import subprocess
    import sys

    busy = "import time\nt = time.process_time()\nwhile time.process_time() - t < 0.4: pass"
    StageRunner().run("child", tmp_path / "s", {"k": 1}, lambda folder, resume: subprocess.run([sys.executable, "-c", busy], check=True) and None)
    done = json.loads((tmp_path / "s" / MARKER).read_text())
    assert done["children_cpu_seconds"] >= 0.35 and done["cpu_seconds"] >= done["children_cpu_seconds"]


def _ran(result: dict) -> set[str]:
    return {r.name for r in result["records"] if r.ran}


def test_replay_stages_resume_after_interruption(pinch: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Interrupted in the third replay, a rerun redoes no completed stage; a contact change or a change to the replay's code redoes only the replays, one to the retargeter's code both."""
    cfg = load_config(PipelineConfig, REPO / "configs" / "pipeline_quick.yaml", TINY)
    out = tmp_path / "run"
    real = Pipeline.stage_replay
    calls = {"n": 0}

    def flaky(self: Pipeline, method: str, seed: int, upstream: str) -> str:
        calls["n"] += 1
        if calls["n"] == 3:
            raise KeyboardInterrupt
        return real(self, method, seed, upstream)

    stages = ("retarget", "replay", "report")
    monkeypatch.setattr(Pipeline, "stage_replay", flaky)
    with pytest.raises(KeyboardInterrupt):
        Pipeline([pinch], cfg, out).run(stages)
    monkeypatch.setattr(Pipeline, "stage_replay", real)
    done = {p.parent.relative_to(out).as_posix() for p in out.glob("**/" + MARKER)}
    assert done == {"retarget/softact/seed0", "replay/softact/seed0", "retarget/softact/seed1", "replay/softact/seed1",
                    "retarget/kinematic/seed0"}
    mtime = (out / "retarget" / "softact" / "seed0" / "pinch.retarget.npz").stat().st_mtime_ns
    second = Pipeline([pinch], cfg, out).run(stages)
    assert _ran(second) == {"replay/kinematic/seed0", "retarget/kinematic/seed1", "replay/kinematic/seed1"}
    assert (out / "retarget" / "softact" / "seed0" / "pinch.retarget.npz").stat().st_mtime_ns == mtime
    assert _ran(Pipeline([pinch], cfg, out).run(stages)) == set()
    changed = load_config(PipelineConfig, REPO / "configs" / "pipeline_quick.yaml", TINY + ["contact.friction=0.3"])
    assert _ran(Pipeline([pinch], changed, out).run(stages)) == {f"replay/{m}/seed{s}" for m in ("softact", "kinematic") for s in (0, 1)}
    rows = json.loads((out / "report" / "metrics.json").read_text())["rows"]["replay"]
    assert len(rows) == 4 and all(np.isfinite(r["tracking_rmse"]) and isinstance(r["success"], bool) for r in rows)
    import softact.study.pipeline as pipeline_module

    real_code = pipeline_module.stage_code
    every = {f"{k}/{m}/seed{s}" for m in ("softact", "kinematic") for s in (0, 1) for k in ("retarget", "replay")}
    for edited, redone in (("replay", {r for r in every if r.startswith("replay/")}), ("retarget", every)):
        monkeypatch.setattr(pipeline_module, "stage_code", lambda kind, e=edited: real_code(kind) + ("+edit" if kind == e else ""))
        assert _ran(Pipeline([pinch], changed, out).run(stages)) == redone
    monkeypatch.setattr(pipeline_module, "stage_code", real_code)
    assert _ran(Pipeline([pinch], changed, out).run(stages)) == every  # back to the code of the folders' last run
    assert json.loads((out / "replay" / "softact" / "seed0" / STAGE_FILE).read_text())["spec"]["code"] == real_code("replay")
    with pytest.raises(ValueError, match="has not completed"):
        Pipeline([pinch], cfg, tmp_path / "empty").run(("replay",))


@pytest.mark.slow
def test_pipeline_end_to_end_resume_and_redo(pinch: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Interrupted in training (leaving a policy file, no checkpoint), a rerun trains afresh without redoing retarget/replay/dataset; a second rerun runs nothing; a contact change redoes replay, train (its observations) and eval only."""
    cfg = load_config(PipelineConfig, REPO / "configs" / "pipeline_quick.yaml", TINY)
    out = tmp_path / "run"
    import softact.policy.train as train_module

    real_train = train_module.train

    def interrupted(config: object, episodes: object, out_dir: Path, **kwargs: object) -> None:
        (Path(out_dir) / "config.json").write_text("{}")  # crashed after writing a policy file, before any checkpoint
        raise KeyboardInterrupt

    monkeypatch.setattr(train_module, "train", interrupted)
    with pytest.raises(KeyboardInterrupt):
        Pipeline([pinch], cfg, out).run()
    assert (out / "dataset" / "softact" / "seed0" / MARKER).is_file()
    assert not (out / "train" / "softact" / "seed0" / MARKER).exists()
    monkeypatch.setattr(train_module, "train", real_train)

    first = Pipeline([pinch], cfg, out, docs=tmp_path / "docs").run()
    assert _ran(first) == {"train/softact/seed0", "eval/softact/seed0", "dataset/kinematic/seed0", "train/kinematic/seed0",
                           "eval/kinematic/seed0"}
    report = json.loads((out / "report" / "metrics.json").read_text())
    assert len(report["rows"]["replay"]) == 2 * 2 and len(report["rows"]["policy"]) == 2
    assert all(np.isfinite(r["tracking_rmse"]) and isinstance(r["success"], bool) for r in report["rows"]["replay"])
    text = (tmp_path / "docs" / "results.md").read_text()
    assert "| tripod_pinch_sphere | softact |" in text and "Where our numbers differ from the paper" in text
    assert (tmp_path / "docs" / "figures" / "results_tracking_rmse.png").stat().st_size > 3000
    assert (out / "train" / "softact" / "seed0" / "model.safetensors").is_file()

    second = Pipeline([pinch], cfg, out).run()
    assert _ran(second) == set()

    changed = load_config(PipelineConfig, REPO / "configs" / "pipeline_quick.yaml", TINY + ["contact.friction=0.3"])
    third = Pipeline([pinch], changed, out).run()
    assert _ran(third) == {f"{k}/{m}/seed{s}" for k in ("replay",) for m in ("softact", "kinematic") for s in (0, 1)} | \
        {f"{k}/{m}/seed0" for k in ("train", "eval") for m in ("softact", "kinematic")}  # training observes contacts


def test_pipeline_command_errors(pinch: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """Bad config values and unknown stages give exit code 2 and a message naming the field."""
    assert main(["pipeline", str(pinch), "--out", str(tmp_path / "r"), "--set", "seeds=0"]) == 2
    assert "seeds" in capsys.readouterr().err
    assert main(["pipeline", str(pinch), "--out", str(tmp_path / "r"), "--stages", "retarget,bogus"]) == 2
    assert "bogus" in capsys.readouterr().err


@pytest.mark.slow
def test_pipeline_fem_stage_on_cpu(pinch: Path, tmp_path: Path) -> None:
    """With replay = fem each seed's trajectories are replayed as the worlds of one model (physical springs under a calibrated planning hand); the report gets the FEM table."""
    over = TINY + ["replay=fem", "fem.device=cpu", "fem.max_frames=2", "fem.settle_time=0.01", "fem.cell=0.008",
                   "retarget.hand.joint_stiffness=0.25", "fem.joint_stiffness=0.2"]
    cfg = load_config(PipelineConfig, REPO / "configs" / "pipeline_quick.yaml", over)
    out = tmp_path / "run"
    res = Pipeline([pinch], cfg, out).run(("retarget", "replay", "fem", "report"))
    assert {"fem/seed0", "fem/seed1"} <= _ran(res)
    fem = [json.loads((out / "fem" / f"seed{s}" / "metrics.json").read_text()) for s in (0, 1)]
    assert all(f["info"]["worlds"] == 2 and f["info"]["frames"] == 2 and len(f["rows"]) == 2 for f in fem)
    assert all(np.isfinite(r["tracking_rmse"]) and r["frames"] == 2 for f in fem for r in f["rows"])
    assert all(f["info"]["config"]["joint_stiffness"] == pytest.approx(0.2) for f in fem)
    text = (out / "report" / "results.md").read_text()
    assert "FEM tracking RMSE" in text and "0.25 N·m/rad joints" in text and "physical 0.2 N·m/rad springs" in text


def test_fem_seeds_replays_only_the_first_seeds(pinch: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """fem.seeds = 1 replays only seed 0 of every method; raising it to 2 replays only seed 1; 0 is rejected."""
    import softact.study.fem as fem_module

    seen: list[int] = []

    def fake_replay(actuation: list, ee_pose: list, fps: float, hand: dict, cfg: object) -> tuple[list, dict]:
        seen.append(len(actuation))
        return [np.zeros((a.shape[0], a.shape[1], 3)) for a in actuation], {"device": "cpu", "worlds": len(actuation), "replay_s": 0.0}

    monkeypatch.setattr(fem_module, "replay_fem", fake_replay)
    cfg = load_config(PipelineConfig, REPO / "configs" / "pipeline_quick.yaml", TINY + ["replay=fem", "fem.seeds=1"])
    out = tmp_path / "run"
    Pipeline([pinch], cfg, out).run(("retarget", "fem"))
    rows = json.loads((out / "fem" / "seed0" / "metrics.json").read_text())["rows"]
    assert seen == [2] and sorted((r["method"], r["seed"]) for r in rows) == [("kinematic", 0), ("softact", 0)]
    assert not (out / "fem" / "seed1").exists()
    cfg = load_config(PipelineConfig, REPO / "configs" / "pipeline_quick.yaml", TINY + ["replay=fem", "fem.seeds=2", "fem.workers=2"])
    res = Pipeline([pinch], cfg, out).run(("retarget", "fem"))
    rows = json.loads((out / "fem" / "seed1" / "metrics.json").read_text())["rows"]
    assert seen == [2, 2] and {(r["method"], r["seed"]) for r in rows} == {("kinematic", 1), ("softact", 1)}
    assert [r.name for r in res["records"] if r.name.startswith("fem") and r.ran] == ["fem/seed1"]
    with pytest.raises(ValueError, match="fem.seeds"):
        load_config(PipelineConfig, REPO / "configs" / "pipeline_quick.yaml", TINY + ["fem.seeds=0"])


def test_fem_diverged_worlds_are_listed_not_averaged(pinch: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """A diverged FEM world is listed, left out of the rows, and summarised with its frame and its peak command."""
    import softact.study.fem as fem_module

    def fake_replay(actuation: list, ee_pose: list, fps: float, hand: dict, cfg: object) -> tuple[list, dict]:
        tips = [np.zeros((a.shape[0], a.shape[1], 3)) for a in actuation]
        tips[1][5:] = np.nan
        return tips, {"device": "cpu", "worlds": len(actuation), "frames": tips[0].shape[0], "replay_s": 0.0, "ms_per_step": 1.0,
                      "diverged": [1], "diverged_at_frame": {1: 20}}

    monkeypatch.setattr(fem_module, "replay_fem", fake_replay)
    cfg = load_config(PipelineConfig, REPO / "configs" / "pipeline_quick.yaml", TINY + ["replay=fem", "fem.seeds=1"])
    out = tmp_path / "run"
    Pipeline([pinch], cfg, out).run(("retarget", "fem"))
    fem = json.loads((out / "fem" / "seed0" / "metrics.json").read_text())
    assert len(fem["rows"]) == 1 and len(fem["diverged"]) == 1
    assert all(np.isfinite(r["tracking_rmse"]) for r in fem["rows"])
    assert {fem["rows"][0]["method"], fem["diverged"][0]["method"]} == {"softact", "kinematic"}
    from softact.retarget import load_result
    from softact.study.report import fem_summary

    pipe = Pipeline([pinch], cfg, out)
    lost, kept = (pipe.fem_worlds()[k][0] for k in (1, 0))
    assert fem["diverged"][0]["method"] == lost
    facts = fem_summary(pipe)["diverged_facts"]
    peak = {m: float(np.abs(load_result(out / "retarget" / m / "seed0" / "pinch.retarget.npz").actuation).max()) for m in (lost, kept)}
    assert facts["frames"] == [20] and facts["command_diverged"] == [peak[lost], peak[lost]] and facts["command_kept_max"] == peak[kept]


def test_learned_baseline_fit_is_recorded_and_reported(pinch: Path, tmp_path: Path) -> None:
    """The learned baseline's retarget stage records how well it inverts its training data; the report quotes it."""
    over = TINY + ["methods=[learned]", "seeds=1", "regressor_samples=3000", "regressor_neighbours=8"]
    cfg = load_config(PipelineConfig, REPO / "configs" / "pipeline_quick.yaml", over)
    out = tmp_path / "run"
    Pipeline([pinch], cfg, out).run(("retarget", "replay", "report"))
    fit = json.loads((out / "retarget" / "learned" / "seed0" / "regressor.json").read_text())
    assert 0 < fit["train_error"] < 0.2 * fit["tip_spread"] and fit["samples"] == 3000
    assert f"its held-out fingertip error on that data is {1e3 * fit['train_error']:.1f} mm" in (out / "report" / "results.md").read_text()


def test_report_explains_a_learned_baseline_that_out_tracks_the_tracker() -> None:
    """The report's nominal-tracking bullet quotes the per-method means, and only where learned beats kinematic."""
    from softact.study.report import _nominal_lines

    rows = [{"method": m, "nominal_rmse": v} for m, v in
            (("kinematic", 0.008), ("kinematic", 0.010), ("learned", 0.001), ("learned", 0.002), ("softact", 0.011))]
    (line,) = _nominal_lines(rows)
    assert "by 9.0 mm RMS" in line and "SoftAct's by 11.0 mm" in line and "misses by 1.5 mm" in line
    worse = [dict(r, nominal_rmse=0.02) if r["method"] == "learned" else r for r in rows]
    assert _nominal_lines(worse) == [] and _nominal_lines([r for r in rows if r["method"] != "learned"]) == []
