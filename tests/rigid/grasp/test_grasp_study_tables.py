"""Study aggregation and table formatting on synthetic stored units (no simulation)."""

from __future__ import annotations

import json
from pathlib import Path

from softact.fileio import write_json_atomic
from softact.rigid.grasp.study import METRICS, PHASES, Study, StudyConfig, format_tables, plot_results, write_docs_tables


def _metrics(v: float) -> dict[str, float]:
    return {m: v for m in METRICS} | {"kept": 1.0, "dropped": 0.0}


def test_collect_tables_plots_and_docs(tmp_path: Path) -> None:
    """Units aggregate to mean ± std per phase; tables have Table 1/2 rows; plots and docs markers are written."""
    out = tmp_path / "study"
    for rep, base in enumerate((1.0, 3.0)):
        unit = {"object": "box", "rep": rep, "K": {}, "phases": {ph: _metrics(base + i) for i, ph in enumerate(PHASES)},
                "corrupt": {f"{k}_{f}": _metrics(base) for k in ("augmented", "plain") for f in range(3)}}
        write_json_atomic(out / "units" / f"drr_box_{rep}.json", unit)
        write_json_atomic(out / "units" / f"drr_small_can_{rep}.json", unit | {"object": "small_can"})
        write_json_atomic(out / "units" / f"reuse_small_can_box_{rep}.json", {"from": "small_can", "to": "box", "rep": rep, "Omega2A": _metrics(base), "Omega1BA": _metrics(base + 1)})
    write_json_atomic(out / "config.json", {"learning": {"demo_duration": 1.0, "correction_duration": 2.0, "eval_duration": 3.0}})
    res = Study(StudyConfig(objects=("box", "small_can")), out, progress=False).collect()
    assert res["drr"]["box"]["Omega2"]["time_in_fc"] == [5.0, 7.0]
    assert res["reuse"]["small_can->box"]["Omega1B"]["rom_index"] == [3.0, 5.0]  # Ω1 of box from scratch
    text = format_tables(res)
    assert "| box | 1.0 ± 0.0" not in text and "| box | 2.0 ± 1.4" in text  # mean 2, sample std √2
    assert "Table 2" in text and "small_can->box" in text and "augmented" in text
    paths = plot_results(res, out)
    assert {p.name for p in paths} == {"refinement.png", "reuse.png", "corrupted_finger.png"}
    doc = tmp_path / "doc.md"
    doc.write_text("intro\n<!-- grasp-study:begin -->\nold\n<!-- grasp-study:end -->\noutro\n")
    write_docs_tables(doc, out, res)
    body = doc.read_text()
    assert "\nold\n" not in body and body.startswith("intro") and body.rstrip().endswith("outro") and "Table 1" in body
    assert json.loads((out / "config.json").read_text())["learning"]["eval_duration"] == 3.0
