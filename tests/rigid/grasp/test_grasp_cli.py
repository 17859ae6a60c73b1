"""`softact grasp eval` end to end on very short trials, and its input errors."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from softact.cli import main
from softact.rigid.grasp.learning import GraspLab, LearningConfig
from softact.rigid.grasp.objects import get_object


def test_grasp_eval_omega0_writes_metrics_and_config(tmp_path: Path) -> None:
    """A demonstration-only model evaluated for 1 s holds the box, matches the library run of its seed and writes config.json."""
    out = tmp_path / "ev"
    rc = main(["grasp", "eval", "--object", "box", "--phase", "Omega0", "--out", str(out),
               "learning.simulator=numpy", "learning.demo_duration=1.0", "learning.eval_duration=1.0", "learning.pre_grasp_duration=0.5"])
    assert rc == 0
    metrics = json.loads((out / "metrics.json").read_text())
    assert 0.0 <= metrics["time_in_fc"] <= 100.0
    assert np.isfinite(metrics["rom_index"]) and metrics["rom_index"] >= 0
    cfg = json.loads((out / "config.json").read_text())
    assert cfg["study"]["learning"]["eval_duration"] == 1.0 and cfg["object"] == "box"
    # The position-grasped Ω0 keeps the box through the perturbations, and the CLI runs the library's loop with --seed.
    assert metrics["dropped"] == 0.0 and metrics["time_in_fc"] > 90.0
    lab = GraspLab(get_object("box"), LearningConfig(simulator="numpy", demo_duration=1.0, eval_duration=1.0, pre_grasp_duration=0.5), seed=0)
    assert metrics == pytest.approx(lab.evaluate(lab.fit(lab.demonstrate())))
    # The same overrides in the --set form every command takes (one KEY=VALUE each).
    assert main(["grasp", "eval", "--object", "box", "--phase", "Omega0", "--seed", "1", "--out", str(tmp_path / "ev1"),
                 "--set", "learning.simulator=numpy", "--set", "learning.demo_duration=1.0", "--set", "learning.eval_duration=1.0",
                 "--set", "learning.pre_grasp_duration=0.5"]) == 0
    assert json.loads((tmp_path / "ev1" / "config.json").read_text())["study"]["learning"] == cfg["study"]["learning"]
    assert json.loads((tmp_path / "ev1" / "metrics.json").read_text())["contact_error"] != metrics["contact_error"]


def test_grasp_eval_bad_inputs(tmp_path: Path, capsys) -> None:
    """Unknown object, unknown config key and a missing model file exit with code 2 and a named error."""
    assert main(["grasp", "eval", "--object", "mug", "--out", str(tmp_path)]) == 2
    assert "mug" in capsys.readouterr().err
    assert main(["grasp", "eval", "--out", str(tmp_path), "learning.nope=1"]) == 2
    assert "nope" in capsys.readouterr().err
    assert main(["grasp", "eval", "--model", str(tmp_path / "missing.npz"), "--out", str(tmp_path)]) == 2
    assert "missing.npz" in capsys.readouterr().err


def test_grasp_hold_reports_held_and_slipping(tmp_path: Path, capsys) -> None:
    """`softact grasp hold --json` on the NumPy stand-in: the box is held with μ = 1, falls with μ = 0; a bad solver exits 2."""
    assert main(["grasp", "hold", "--solver", "numpy", "--object", "box", "--json", "--out", str(tmp_path / "h1")]) == 0
    held = json.loads(capsys.readouterr().out)
    assert held["held"] and json.loads((tmp_path / "h1" / "result.json").read_text()) == held
    assert main(["grasp", "hold", "--solver", "numpy", "--object", "box", "--friction", "0", "--json"]) == 0
    assert not json.loads(capsys.readouterr().out)["held"]
    assert main(["grasp", "hold", "--solver", "bullet"]) == 2
    assert "bullet" in capsys.readouterr().err


def test_grasp_hold_table_carries_units(tmp_path: Path, capsys) -> None:
    """The default `grasp hold` printout gives sag, creep and drift in mm and mm/s, equal to result.json's SI values."""
    assert main(["grasp", "hold", "--solver", "numpy", "--object", "box", "--out", str(tmp_path / "h")]) == 0
    text = capsys.readouterr().out
    res = json.loads((tmp_path / "h" / "result.json").read_text())
    assert f"{res['sag'] * 1e3:.2f} mm" in text and f"{res['creep_rate'] * 1e3:.2f} mm/s" in text
    assert f"{res['drift'] * 1e3:.2f} mm" in text and "sensor units" in text
    assert "held" in text and "yes" in text
    assert "{" not in text  # a table, not raw JSON


def test_grasp_eval_printout_carries_units(tmp_path: Path, capsys) -> None:
    """`grasp eval` prints every metric with its unit (deg, %, sensor units, deg/s), metrics.json keeps the plain keys."""
    from softact.commands.grasp import METRIC_UNITS

    out = tmp_path / "ev"
    assert main(["grasp", "eval", "--object", "box", "--phase", "Omega0", "--out", str(out),
                 "learning.simulator=numpy", "learning.demo_duration=0.5", "learning.eval_duration=0.5",
                 "learning.pre_grasp_duration=0.3"]) == 0
    lines = capsys.readouterr().out.splitlines()
    metrics = json.loads((out / "metrics.json").read_text())
    assert set(metrics) <= set(METRIC_UNITS)
    by_key = {line.split()[0]: line for line in lines}
    assert set(by_key) == set(metrics)
    for key in ("rom_thumb_opposition", "rom_thumb", "rom_index", "rom_middle"):
        assert f"{metrics[key]:.3f}  deg " in by_key[key]
    assert " % " in by_key["time_in_fc"] and "deg/s" in by_key["shakiness"] and "sensor units" in by_key["contact_error"]


def test_grasp_eval_model_that_is_not_an_npz_names_file_and_format(tmp_path: Path, capsys) -> None:
    """`--model` pointing at a text file or a bare .npy array exits 2 naming the file and the expected .npz archive (no numpy traceback)."""
    text = tmp_path / "notes.npz"
    text.write_text("not a model\n")
    arr = tmp_path / "array.npy"
    np.save(arr, np.zeros(3))
    for path in (text, arr):
        assert main(["grasp", "eval", "--model", str(path), "--out", str(tmp_path / "ev"), "learning.simulator=numpy"]) == 2
        err = capsys.readouterr().err
        assert path.name in err and ".npz model archive" in err


def test_grasp_eval_bad_corrupt_finger_is_rejected_before_any_work(tmp_path: Path, capsys, monkeypatch) -> None:
    """`--corrupt-finger 5` exits 2 naming the option before the lab (simulator, development) is built."""
    import softact.rigid.grasp.learning as learning

    def no_lab(*args, **kwargs):
        raise AssertionError("GraspLab built before --corrupt-finger was checked")

    monkeypatch.setattr(learning, "GraspLab", no_lab)
    assert main(["grasp", "eval", "--corrupt-finger", "5", "--out", str(tmp_path / "ev")]) == 2
    err = capsys.readouterr().err
    assert "--corrupt-finger" in err and "5" in err
    assert main(["grasp", "eval", "--phase", "Omega7", "--out", str(tmp_path / "ev")]) == 2
    assert "--phase" in capsys.readouterr().err


def test_grasp_study_docs_without_markers_is_rejected_before_the_study(tmp_path: Path, capsys, monkeypatch) -> None:
    """`grasp study --docs F` with F lacking the study markers exits 2 naming F and the markers, without running a unit."""
    from softact.rigid.grasp.study import DOC_BEGIN, Study

    def no_run(self):
        raise AssertionError("the study ran before --docs was checked")

    monkeypatch.setattr(Study, "run", no_run)
    doc = tmp_path / "page.md"
    doc.write_text("# a page without the markers\n")
    assert main(["grasp", "study", "--out", str(tmp_path / "st"), "--docs", str(doc), "learning.simulator=numpy"]) == 2
    err = capsys.readouterr().err
    assert "page.md" in err and DOC_BEGIN in err
    doc.write_text("<!-- grasp-study:end -->\n<!-- grasp-study:begin -->\n")  # both, in the wrong order
    assert main(["grasp", "study", "--out", str(tmp_path / "st"), "--docs", str(doc), "learning.simulator=numpy"]) == 2
    assert "in that order" in capsys.readouterr().err
