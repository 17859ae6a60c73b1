"""Study aggregation and table formatting on synthetic stored units (no simulation)."""

from __future__ import annotations

import json
import logging
from pathlib import Path

from softact.fileio import write_json_atomic as _write
from softact.rigid.grasp.learning import LearningConfig
from softact.rigid.grasp.study import METRICS, PHASES, Study, StudyConfig, format_tables, plot_results, write_docs_tables


def _metrics(v: float) -> dict[str, float]:
    return {m: v for m in METRICS} | {"kept": 1.0, "dropped": 0.0}


def test_collect_tables_plots_and_docs(tmp_path: Path) -> None:
    """Units aggregate to mean ± std per phase; tables have Table 1/2 rows; plots and docs markers are written."""
    out = tmp_path / "study"
    study = Study(StudyConfig(objects=("box", "small_can")), out, progress=False)

    def write_json_atomic(path: Path, unit: dict) -> None:
        name = tuple(path.stem.split("_"))
        key = ("drr", "_".join(name[1:-1]), name[-1]) if name[0] == "drr" else ("reuse", "small_can", "box", name[-1])
        _write(path, unit | {"spec_hash": study.unit_hash(key)})

    for rep, base in enumerate((1.0, 3.0)):
        unit = {"object": "box", "rep": rep, "K": {}, "phases": {ph: _metrics(base + i) for i, ph in enumerate(PHASES)},
                "corrupt": {f"{k}_{f}": _metrics(base) for k in ("augmented", "plain") for f in range(3)}}
        write_json_atomic(out / "units" / f"drr_box_{rep}.json", unit)
        write_json_atomic(out / "units" / f"drr_small_can_{rep}.json", unit | {"object": "small_can"})
        write_json_atomic(out / "units" / f"reuse_small_can_box_{rep}.json", {"from": "small_can", "to": "box", "rep": rep, "Omega2A": _metrics(base), "Omega1BA": _metrics(base + 1),
                                                                          "fallbacks": [{"phase": "replay", "valid": 7, "samples": 300}] if rep else []})
    _write(out / "units" / "drr_ruler_0.json", {"object": "ruler", "rep": 0, "K": {}, "phases": {}})  # not in this config
    _write(out / "config.json", {"learning": {"demo_duration": 1.0, "correction_duration": 2.0, "eval_duration": 3.0}})
    res = study.collect()
    assert "ruler" not in res["drr"]
    assert res["drr"]["box"]["Omega2"]["time_in_fc"] == [5.0, 7.0]
    assert res["reuse"]["small_can->box"]["Omega1B"]["rom_index"] == [3.0, 5.0]  # Ω1 of box from scratch
    text = format_tables(res)
    assert "| box | 1.0 ± 0.0" not in text and "| box | 2.0 ± 1.4" in text  # mean 2, sample std √2
    assert res["fallbacks"] == [{"unit": "reuse_small_can_box_1", "phase": "replay", "valid": 7, "samples": 300}]
    assert "reuse_small_can_box_1 replay (7/300 valid)" in text
    assert "Table 2" in text and "small_can->box" in text and "augmented" in text
    paths = plot_results(res, out)
    assert {p.name for p in paths} == {"refinement.png", "reuse.png", "corrupted_finger.png"}
    doc = tmp_path / "doc.md"
    doc.write_text("intro\n<!-- grasp-study:begin -->\nold\n<!-- grasp-study:end -->\noutro\n")
    write_docs_tables(doc, out, res)
    body = doc.read_text()
    assert "\nold\n" not in body and body.startswith("intro") and body.rstrip().endswith("outro") and "Table 1" in body
    assert json.loads((out / "config.json").read_text())["learning"]["eval_duration"] == 3.0


def test_resume_redoes_units_of_a_changed_config_only(tmp_path: Path, monkeypatch, caplog) -> None:
    """A rerun with the same config and code skips stored units; a changed config or code (or an unhashed unit) redoes them with a warning."""
    calls: list[tuple] = []

    def fake_drr(self, obj: str, rep: int) -> dict:
        calls.append((obj, rep, self.cfg.learning.eval_duration))
        return {"object": obj, "rep": rep, "K": {}, "phases": {ph: _metrics(self.cfg.learning.eval_duration) for ph in PHASES}}

    monkeypatch.setattr(Study, "_drr", fake_drr)
    out = tmp_path / "study"

    def cfg(eval_duration: float) -> StudyConfig:
        return StudyConfig(objects=("box",), repetitions=2, reuse=False, corrupt=False, learning=LearningConfig(simulator="numpy", eval_duration=eval_duration))

    Study(cfg(1.0), out, progress=False).run()
    assert len(calls) == 2
    Study(cfg(1.0), out, progress=False).run()
    assert len(calls) == 2  # unchanged config: nothing redone
    with caplog.at_level(logging.WARNING, logger="softact.rigid.grasp.study"):
        res = Study(cfg(2.0), out, progress=False).run()
    assert sorted(calls[2:]) == [("box", 0, 2.0), ("box", 1, 2.0)]
    assert "redoing" in caplog.text
    assert res["drr"]["box"]["Omega0"]["time_in_fc"] == [2.0, 2.0]
    # A unit stored without a hash (an older study) is redone too, the other one is kept.
    path = out / "units" / "drr_box_1.json"
    _write(path, {k: v for k, v in json.loads(path.read_text()).items() if k != "spec_hash"})
    Study(cfg(2.0), out, progress=False).run()
    assert calls[4:] == [("box", 1, 2.0)]
    # A change to the code the units run redoes them all.
    import softact.rigid.grasp.study as study_module

    real = study_module.code_digest
    monkeypatch.setattr(study_module, "code_digest", lambda *args, **kwargs: real(*args, **kwargs) + "+edit")
    Study(cfg(2.0), out, progress=False).run()
    assert sorted(calls[5:]) == [("box", 0, 2.0), ("box", 1, 2.0)]


def test_reuse_unit_hash_follows_its_source_drr_unit() -> None:
    """A reuse unit's hash changes with its source object's DRR spec (e.g. the corrupt flag) and with the seed."""
    base = Study(StudyConfig(objects=("small_can", "box")), "unused", progress=False)
    unit = ("reuse", "small_can", "box", "0")
    other = Study(StudyConfig(objects=("small_can", "box"), corrupt=False), "unused", progress=False)
    seeded = Study(StudyConfig(objects=("small_can", "box"), seed=1), "unused", progress=False)
    assert base.unit_hash(unit) == Study(StudyConfig(objects=("small_can", "box")), "unused", progress=False).unit_hash(unit)
    assert other.unit_hash(unit) != base.unit_hash(unit)
    assert seeded.unit_hash(unit) != base.unit_hash(unit)
    assert base.unit_hash(("drr", "box", "0")) != base.unit_hash(("drr", "box", "1"))
