"""Study aggregation and table formatting on synthetic stored units (no simulation)."""

from __future__ import annotations

import dataclasses
import json
import logging
from pathlib import Path

import pytest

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


def _reuse_study_with_one_empty_trial(tmp_path: Path) -> tuple[Study, dict]:
    """Three reuse repetitions of small_can -> box; in rep 1 the directly reused Ω2^A keeps no sample within the model."""
    import numpy as np

    out = tmp_path / "study"
    study = Study(StudyConfig(objects=("box", "small_can"), repetitions=3, corrupt=False), out, progress=False)
    for rep in range(3):
        for obj in ("box", "small_can"):
            _write(out / "units" / f"drr_{obj}_{rep}.json", {"object": obj, "rep": rep, "K": {}, "phases": {ph: _metrics(10.0 + rep) for ph in PHASES},
                                                              "spec_hash": study.unit_hash(("drr", obj, str(rep)))})
        direct = _metrics(12.0)
        if rep == 1:  # what trace_metrics gives for a trial with kept = 0: ranges 0, no contact error, no shakiness
            direct = {m: 0.0 for m in METRICS if m.startswith("rom_")} | {"time_in_fc": 100.0, "contact_error": float("nan"),
                                                                            "shakiness": float("nan"), "kept": 0.0, "dropped": 0.0}
        _write(out / "units" / f"reuse_small_can_box_{rep}.json", {"from": "small_can", "to": "box", "rep": rep, "fallbacks": [], "Omega2A": direct,
                                                                   "Omega1BA": _metrics(11.0), "spec_hash": study.unit_hash(("reuse", "small_can", "box", str(rep)))})
    res = study.collect()
    assert np.isnan(res["reuse"]["small_can->box"]["Omega2A"]["contact_error"][1])
    return study, res


def test_trial_without_kept_samples_is_counted_not_dropped(tmp_path: Path) -> None:
    """A reuse trial that keeps no sample counts as range 0 in the ratio check (n = 3 of 3, not 2) and its missing
    contact error and shakiness show as (n = 2 of 3) in Table 2 and in the listed trials."""
    from softact.rigid.grasp.stats import study_checks

    _, res = _reuse_study_with_one_empty_trial(tmp_path)
    assert res["missing"] == [{"unit": "reuse_small_can_box_1", "phase": "Omega2A", "metrics": ["contact_error", "shakiness"], "kept": 0.0}]
    row = next(r for r in study_checks(res) if r["comparison"].startswith("small_can->box: Omega2^A"))
    assert row["n"] == 3 and row["n_total"] == 3
    assert row["ratio"] == pytest.approx((12.0 + 0.0 + 12.0) / 3 / 11.0)  # the empty trial's 0 is in the mean; Ω1^B is 11 per group
    assert row["verdict"].startswith("not shown")  # one zero in three: the bootstrap's lower end is 0
    text = format_tables(res)
    assert "| small_can->box | 12.0 ± 0.0 (n = 2 of 3) |" in text  # contact error: two values of three, said so
    assert "reuse_small_can_box_1 Omega2A (contact_error, shakiness; kept 0.0 %)" in text
    assert "| small_can->box | 8.0 ± 6.9 |" in text  # thumb opposition range with the 0: mean 8, std of (12, 0, 12)


def test_checks_that_lose_repetitions_say_so(tmp_path: Path) -> None:
    """A paired check with a NaN in one of its pairs reports "k of N" and says how many were left out instead of a bare "holds"."""
    import numpy as np

    from softact.rigid.grasp.stats import format_checks, paired_greater, study_checks

    rng = np.random.default_rng(0)
    ph = {"Omega0": 5.0, "Omega1~": 20.0, "Omega1": 10.0, "Omega2~": 20.0, "Omega2": 15.0}

    def phase(p: str) -> dict[str, list[float]]:
        vals = {f"rom_{g}": list(ph[p] + rng.normal(0, 0.3, 3)) for g in ("thumb_opposition", "thumb", "index", "middle")}
        err = list(ph[p] + rng.normal(0, 0.3, 3))
        if p == "Omega1":
            err[2] = float("nan")
        return vals | {"time_in_fc": [100.0] * 3, "contact_error": err, "shakiness": [0.1] * 3}

    results = {"drr": {o: {p: phase(p) for p in ph} for o in ("box", "ruler")}, "reuse": {}, "corrupt": {}}
    rows = {r["comparison"]: r for r in study_checks(results)}
    lost = rows["Omega1 < Omega1~"]
    assert lost["n"] == 4 and lost["n_total"] == 6
    assert lost["verdict"] == "holds — 2 of 6 without a value, left out"
    assert rows["Omega2 < Omega2~"]["verdict"] == "holds"
    table = format_checks(list(rows.values()))
    assert "| Omega1 < Omega1~ | 4 of 6 |" in table and "| Omega2 < Omega2~ | 6 |" in table
    assert paired_greater(np.array([1.0, np.nan, 3.0]), np.zeros(3))["n_total"] == 3


def test_failed_demonstration_is_recorded_and_the_study_goes_on(tmp_path: Path, monkeypatch) -> None:
    """A DRR unit whose demonstration never holds the object is stored as failed (its reuse unit too), the other units
    run, a rerun keeps it, and its repetitions show as "no value" in the tables and checks."""
    import math

    import softact.rigid.grasp.study as study_module
    from softact.rigid.grasp.learning import TooFewValidSamples
    from softact.rigid.grasp.stats import study_checks

    developed: list[tuple[str, int]] = []

    class FakeModel:
        n_components_ = 2

    class FakeLab:
        def __init__(self, obj, cfg, seed: int, eval_seed: int | None = None) -> None:
            self.obj, self.fallbacks = obj, []

        def develop(self) -> dict:
            developed.append((self.obj.name, len(developed)))
            if self.obj.name == "box":
                raise TooFewValidSamples("GraspLab.fit (box): only 3 of 100 samples have every fingertip in contact")
            return {ph: FakeModel() for ph in PHASES}

        def evaluate(self, model, **kwargs) -> dict:
            return _metrics(4.0)

    monkeypatch.setattr(study_module, "GraspLab", FakeLab)
    monkeypatch.setattr(study_module, "_save_model", lambda path, model: None)
    cfg = StudyConfig(objects=("box", "big_can"), repetitions=2, corrupt=True, learning=LearningConfig(simulator="numpy"))
    res = Study(cfg, tmp_path / "st", progress=False).run()
    assert len(developed) == 4
    assert [f["unit"] for f in res["failed"]] == ["drr_box_0", "drr_box_1", "reuse_box_big_can_0", "reuse_box_big_can_1"]
    assert "only 3 of 100" in res["failed"][0]["reason"] and "drr_box_0" in res["failed"][2]["reason"]
    assert all(math.isnan(v) for v in res["drr"]["box"]["Omega2"]["rom_index"]) and len(res["drr"]["box"]["Omega2"]["rom_index"]) == 2
    assert len(res["corrupt"]["plain"]["shakiness"]) == 12  # 2 objects × 2 reps × 3 fingers, the failed ones as NaN
    text = (tmp_path / "st" / "tables.md").read_text()
    assert "Failed units" in text and "| box | n/a (n = 0 of 2) |" in text
    rows = {r["comparison"]: r for r in study_checks(res)}
    assert rows["Omega1 > Omega0"]["n_total"] == 4 and "2 of 4 without a value" in rows["Omega1 > Omega0"]["verdict"]
    Study(cfg, tmp_path / "st", progress=False).run()
    assert len(developed) == 4  # the failed units are stored, not redone


def test_common_random_numbers_share_the_eval_seed_of_object_and_repetition(tmp_path: Path, monkeypatch) -> None:
    """With common_random_numbers, B's DRR unit and the reuse unit A -> B of a repetition get one evaluation seed (another per repetition);
    off (the default) no lab gets one and the units' specification has no such key."""
    import softact.rigid.grasp.study as study_module

    seeds: dict[tuple[str, int], int | None] = {}

    class Model:
        n_components_ = 1

    class RecordingLab:
        def __init__(self, obj, cfg, seed: int, eval_seed: int | None = None) -> None:
            self.obj, self.fallbacks, self.eval_seed = obj, [], eval_seed

        def develop(self) -> dict:
            seeds[("drr", self.obj.name)] = self.eval_seed
            return {ph: Model() for ph in PHASES}

        def evaluate(self, model, **kwargs) -> dict:
            return _metrics(1.0)

        def refine(self, model) -> tuple:
            seeds[("reuse", self.obj.name)] = self.eval_seed
            return Model(), Model()

    monkeypatch.setattr(study_module, "GraspLab", RecordingLab)
    monkeypatch.setattr(study_module, "_save_model", lambda path, model: path.parent.mkdir(parents=True, exist_ok=True) or path.write_bytes(b""))
    monkeypatch.setattr(study_module, "load_model", lambda path: Model())
    on = StudyConfig(objects=("small_can", "box"), repetitions=2, corrupt=False, common_random_numbers=True, learning=LearningConfig(simulator="numpy"))
    study = Study(on, tmp_path / "on", progress=False)
    study.run_unit(("drr", "small_can", "0"))
    study.run_unit(("drr", "box", "0"))
    study.run_unit(("reuse", "small_can", "box", "0"))
    assert seeds[("reuse", "box")] == seeds[("drr", "box")] is not None
    assert seeds[("drr", "small_can")] not in (None, seeds[("drr", "box")])
    study.run_unit(("drr", "box", "1"))
    assert seeds[("drr", "box")] != seeds[("reuse", "box")]  # repetition 1 has its own perturbation
    off = dataclasses.replace(on, common_random_numbers=False)
    assert "common_random_numbers" not in Study(off, "unused", progress=False).unit_spec(("drr", "box", "0"))
    assert Study(off, "unused", progress=False).unit_hash(("drr", "box", "0")) != study.unit_hash(("drr", "box", "0"))
    Study(off, tmp_path / "off", progress=False).run_unit(("drr", "box", "0"))
    assert seeds[("drr", "box")] is None
