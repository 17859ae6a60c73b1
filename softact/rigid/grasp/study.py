"""The study of Sauser et al. (2012) §4–5 on the simulator: refinement (Table 1), reuse (Table 2)
and the corrupted-finger experiment (Fig. 12), with tables, plots and the recorded config.

Every (object, repetition) uses its own seed, derived from the study seed, so results are
reproducible and a resumed study recomputes nothing it already stored: each finished unit of work
is written to ``<out>/units/<name>.json`` atomically, with the hash of everything it depends on
(:meth:`Study.unit_hash`), and skipped on the next run only when that hash still matches; a unit
whose hash differs (changed config, seed, object, source model, code of :data:`UNIT_CODE` or
:data:`UNIT_VERSION`) is redone.
"""

from __future__ import annotations

import json
import logging
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from softact.config import config_to_dict, require
from softact.fileio import save_npz_atomic, write_json_atomic, write_text_atomic
from softact.rigid.grasp.gmr import ReliableGMR
from softact.rigid.grasp.learning import GraspLab, LearningConfig, TooFewValidSamples
from softact.rigid.grasp.metrics import GROUPS
from softact.rigid.grasp.objects import get_object
from softact.rigid.grasp.stats import format_checks, study_checks
from softact.study.stages import code_digest, spec_hash

log = logging.getLogger(__name__)

PHASES = ("Omega0", "Omega1~", "Omega1", "Omega2~", "Omega2")
REUSE_PAIRS = (("big_can", "small_can"), ("box", "big_can"), ("small_can", "box"))
METRICS = tuple(f"rom_{g}" for g in GROUPS) + ("time_in_fc", "contact_error", "shakiness")
LABELS = {
    "rom_thumb_opposition": "Range of motion: thumb opposition (deg)",
    "rom_thumb": "Range of motion: thumb finger (deg)",
    "rom_index": "Range of motion: index finger (deg)",
    "rom_middle": "Range of motion: middle finger (deg)",
    "time_in_fc": "Time in force-closure (%)",
    "contact_error": "Contact error (sensor unit)",
    "shakiness": "Shakiness (deg/s)",
}


@dataclass(kw_only=True, frozen=True)
class StudyConfig:
    """What the study runs."""

    learning: LearningConfig = field(default_factory=LearningConfig)
    """Teacher, model and evaluation settings."""
    objects: tuple[str, ...] = ("small_can", "big_can", "box", "ruler")
    """Objects of the refinement study."""
    repetitions: int = 3
    """Repetitions per object (each a full DRR development with its own seed)."""
    reuse: bool = True
    """Run the reuse study on the pairs of Table 2 whose objects are both in ``objects``."""
    corrupt: bool = True
    """Run the corrupted-finger experiment (augmented vs plain Ω2, each finger, each repetition)."""
    seed: int = 0
    """Study seed."""
    common_random_numbers: bool = False
    """Evaluate every model of repetition r on object B under the same perturbation signal and sensor
    noise (a seed per (object, repetition): the five DRR phases, the corrupted-finger runs, and the
    reuse models Ω2^A on B and Ω1^{B←A} against B's scratch Ω1^B). Off by default, as in the shipped
    tables, where each evaluation draws a new perturbation from its unit's generator in turn."""

    def __post_init__(self) -> None:
        require(self.repetitions >= 1, "repetitions", f"must be >= 1, got {self.repetitions}")
        require(len(self.objects) >= 1, "objects", "need at least one object")
        for name in self.objects:
            get_object(name)


def _unit_seed(seed: int, *parts: str | int) -> int:
    key = "/".join(str(p) for p in (seed,) + parts)
    return int(np.random.SeedSequence([ord(ch) for ch in key]).generate_state(1)[0])


def _save_model(path: Path, model: ReliableGMR) -> None:
    save_npz_atomic(path, model.to_arrays())


UNIT_VERSION = 4
"""Version of what a unit computes, part of every unit's hash. Code changes are caught by the
digest of :data:`UNIT_CODE`; bump it for a change the digest cannot see (e.g. of a dependency's
behaviour) (2: shakiness on the contiguous trace; 3: no fit on invalid samples, ``fallbacks`` recorded;
4: range of motion 0 for a trial with no sample within the model, failed demonstrations stored as failed units)."""

UNIT_CODE = ("softact.rigid.grasp.learning", "softact.rigid.grasp.gmr", "softact.rigid.grasp.objects")
"""The modules a unit runs: their code, that of every softact module they import and this module's
(:func:`softact.study.stages.code_digest`, comments and docstrings left out) are part of every
unit's hash, so a code change redoes the units."""


QUICK_OVERRIDES = (
    "learning.demo_duration=2.0",
    "learning.correction_duration=6.0",
    "learning.eval_duration=4.0",
    "learning.k_max=4",
)
"""What ``--quick`` changes (mirrored in ``configs/grasp_quick.yaml``)."""


def load_model(path: Path) -> ReliableGMR:
    """Load a model written by the study (``models/<object>/rep<r>/<phase>.npz``).

    Raises:
        InputError: Unreadable file, a file that is not an ``.npz`` archive (e.g. a ``.npy``
            array or a text file), or a missing key.
    """
    import zipfile

    from softact.errors import InputError

    expected = "an .npz model archive written by the study (keys weights, means, covariances, layout, thresholds)"
    try:
        z = np.load(path, allow_pickle=False)
    except OSError as exc:
        raise InputError(f"{path}: cannot read model ({exc}); expected {expected}") from exc
    except (ValueError, EOFError, zipfile.BadZipFile) as exc:
        raise InputError(f"{path}: not a model file ({exc}); expected {expected}") from exc
    if not isinstance(z, np.lib.npyio.NpzFile):
        raise InputError(f"{path}: holds a single {type(z).__name__}, not a model; expected {expected}")
    with z:
        try:
            arrays = {k: z[k] for k in z.files}
        except (OSError, ValueError, EOFError, zipfile.BadZipFile) as exc:
            raise InputError(f"{path}: cannot read the model's arrays ({exc}); expected {expected}") from exc
    return ReliableGMR.from_arrays(arrays, source=str(path))


class Study:
    """Runs (and resumes) the study into ``out``.

    Args:
        config: Study settings.
        out: Output folder (units, models, tables, plots, config.json).
        progress: Show a tqdm bar.
    """

    def __init__(self, config: StudyConfig, out: str | Path, progress: bool = True, workers: int = 1) -> None:
        self.cfg = config
        self.out = Path(out)
        self.progress = progress
        self.workers = max(1, int(workers))

    def _units(self) -> list[tuple[str, ...]]:
        units: list[tuple[str, ...]] = []
        for rep in range(self.cfg.repetitions):
            for obj in self.cfg.objects:
                units.append(("drr", obj, str(rep)))
        if self.cfg.reuse:
            for a, b in REUSE_PAIRS:
                if a in self.cfg.objects and b in self.cfg.objects:
                    for rep in range(self.cfg.repetitions):
                        units.append(("reuse", a, b, str(rep)))
        return units

    def run(self) -> dict:
        """Run every unit not yet stored, then write tables, plots and the summary."""
        from tqdm import tqdm

        self.out.mkdir(parents=True, exist_ok=True)
        write_json_atomic(self.out / "config.json", config_to_dict(self.cfg))
        todo = [u for u in self._units() if not self._is_current(u)]
        bar = tqdm(total=len(todo), desc="grasp study", disable=not self.progress)
        # DRR units are independent; reuse units need the DRR models, so they run afterwards.
        for stage in ("drr", "reuse"):
            batch = [u for u in todo if u[0] == stage]
            if self.workers > 1 and len(batch) > 1:
                from concurrent.futures import ProcessPoolExecutor

                with ProcessPoolExecutor(max_workers=self.workers) as pool:
                    for _ in pool.map(self.run_unit, batch):
                        bar.update(1)
            else:
                for unit in batch:
                    self.run_unit(unit)
                    bar.update(1)
        bar.close()
        results = self.collect()
        write_json_atomic(self.out / "results.json", results | {"checks": study_checks(results)})
        write_text_atomic(self.out / "tables.md", format_tables(results))
        plot_results(results, self.out)
        return results

    def _unit_path(self, unit: tuple[str, ...]) -> Path:
        return self.out / "units" / ("_".join(unit) + ".json")

    def unit_spec(self, unit: tuple[str, ...]) -> dict:
        """Everything the result of ``unit`` depends on: unit version, code digest, learning config, study seed,
        common random numbers (when on), the objects, the corrupted-finger flag (DRR) and the hash of the
        source DRR unit (reuse)."""
        spec = {"version": UNIT_VERSION, "code": code_digest(UNIT_CODE, shallow=(__name__,)), "unit": list(unit),
                "seed": self.cfg.seed, "learning": config_to_dict(self.cfg.learning)}
        if self.cfg.common_random_numbers:  # only when on, so the default's specification keeps its form
            spec["common_random_numbers"] = True
        if unit[0] == "drr":
            return spec | {"object": config_to_dict(get_object(unit[1])), "corrupt": self.cfg.corrupt}
        a, b, rep = unit[1], unit[2], unit[3]
        return spec | {"objects": [config_to_dict(get_object(a)), config_to_dict(get_object(b))], "source": self.unit_hash(("drr", a, rep))}

    def unit_hash(self, unit: tuple[str, ...]) -> str:
        """Hash of :meth:`unit_spec`, stored in the unit's file as ``spec_hash``."""
        return spec_hash(self.unit_spec(unit))

    def _stored_hash(self, unit: tuple[str, ...]) -> str | None:
        path = self._unit_path(unit)
        if not path.exists():
            return None
        try:
            return json.loads(path.read_text()).get("spec_hash", "")
        except (OSError, ValueError):
            return ""

    def _is_current(self, unit: tuple[str, ...]) -> bool:
        """Whether ``unit`` is stored with the hash of the current config (logs why it is redone if not)."""
        stored = self._stored_hash(unit)
        if stored is None:
            return False
        if stored != self.unit_hash(unit):
            log.warning("%s: stored under another config or code version (hash %s, now %s); redoing it",
                        self._unit_path(unit), stored or "missing", self.unit_hash(unit))
            return False
        return True

    def run_unit(self, unit: tuple[str, ...]) -> None:
        """Run one unit (``("drr", obj, rep)`` or ``("reuse", a, b, rep)``) and store its metrics and hash."""
        result = self._drr(unit[1], int(unit[2])) if unit[0] == "drr" else self._reuse(unit[1], unit[2], int(unit[3]))
        write_json_atomic(self._unit_path(unit), result | {"spec_hash": self.unit_hash(unit)})

    def _drr(self, obj_name: str, rep: int) -> dict:
        cfg = self.cfg.learning
        lab = GraspLab(get_object(obj_name), cfg, _unit_seed(self.cfg.seed, "drr", obj_name, rep), eval_seed=self._eval_seed(obj_name, rep))
        try:
            models = lab.develop()
        except TooFewValidSamples as exc:
            # The demonstration never held the object: no model to refine or evaluate. The unit is
            # stored as failed (its repetition counts as "no value" in every table and check) and
            # the study goes on with the other units.
            log.warning("drr %s rep %d failed: %s", obj_name, rep, exc)
            return {"object": obj_name, "rep": rep, "failed": f"demonstration: {exc}", "fallbacks": list(lab.fallbacks)}
        mdir = self.out / "models" / obj_name / f"rep{rep}"
        for name, m in models.items():
            _save_model(mdir / f"{name.replace('~', '_tilde')}.npz", m)
        out: dict = {"object": obj_name, "rep": rep, "K": {n: m.n_components_ for n, m in models.items()}, "fallbacks": list(lab.fallbacks), "phases": {}}
        for name in PHASES:
            out["phases"][name] = lab.evaluate(models[name])
        if self.cfg.corrupt:
            out["corrupt"] = {}
            for finger in range(3):
                for aug in (True, False):
                    out["corrupt"][f"{'augmented' if aug else 'plain'}_{finger}"] = lab.evaluate(models["Omega2"], augmented=aug, corrupt_finger=finger)
        return out

    def _eval_seed(self, obj_name: str, rep: int) -> int | None:
        """The evaluation seed of ``obj_name``'s repetition ``rep`` with common random numbers, else ``None``."""
        return _unit_seed(self.cfg.seed, "eval", obj_name, rep) if self.cfg.common_random_numbers else None

    def _reuse(self, a: str, b: str, rep: int) -> dict:
        src = self.out / "models" / a / f"rep{rep}" / "Omega2.npz"
        if not src.exists():
            source = self._unit_path(("drr", a, str(rep)))
            failed = json.loads(source.read_text()).get("failed") if source.exists() else None
            if failed:
                log.warning("reuse %s -> %s rep %d: its source unit %s failed; recording this unit as failed", a, b, rep, source.name)
                return {"from": a, "to": b, "rep": rep, "failed": f"source unit {source.stem} failed ({failed})", "fallbacks": []}
            raise FileNotFoundError(f"{src}: the DRR model of {a} (rep {rep}) must be built first")
        model_a = load_model(src)
        lab = GraspLab(get_object(b), self.cfg.learning, _unit_seed(self.cfg.seed, "reuse", a, b, rep), eval_seed=self._eval_seed(b, rep))
        direct = lab.evaluate(model_a)
        _, refined = lab.refine(model_a)
        _save_model(self.out / "models" / b / f"rep{rep}" / f"Omega1_from_{a}.npz", refined)
        return {"from": a, "to": b, "rep": rep, "fallbacks": list(lab.fallbacks), "Omega2A": direct, "Omega1BA": lab.evaluate(refined)}

    def collect(self) -> dict:
        """Aggregate the stored units of the current config into mean ± std tables (JSON-friendly).

        Units of other configs (a stale hash, or a unit the config no longer has) are left out.
        A repetition never vanishes from a list: a failed unit (a demonstration that never held the
        object, or a reuse unit whose source failed) gives NaN for every metric of its phases and is
        listed in ``failed`` (``{"unit", "reason"}``); a metric without a value in a unit that ran
        (contact error or shakiness of a trial with no sample within the model) is NaN and listed
        in ``missing`` (``{"unit", "phase", "metrics", "kept"}``). The tables print the count of
        values per cell and these lists; the checks count what they leave out.
        """
        drr: dict[str, dict[str, dict[str, list[float]]]] = {}
        corrupt: dict[str, dict[str, list[float]]] = {}
        reuse: dict[str, dict[str, dict[str, list[float]]]] = {}
        fallbacks: list[dict] = []
        failed: list[dict] = []
        missing: list[dict] = []
        nan_metrics = {k: float("nan") for k in METRICS}

        def note_missing(unit: str, phase: str, met: dict, keys: tuple[str, ...] = METRICS) -> None:
            bad = [k for k in keys if not np.isfinite(float(met[k]))]
            if bad:
                missing.append({"unit": unit, "phase": phase, "metrics": bad, "kept": float(met.get("kept", float("nan")))})

        for unit in sorted(self._units(), key=lambda u: self._unit_path(u).name):
            if self._stored_hash(unit) is None:
                continue
            if not self._is_current(unit):
                continue
            path = self._unit_path(unit)
            u = json.loads(path.read_text())
            fallbacks += [{"unit": path.stem} | fb for fb in u.get("fallbacks", [])]
            if u.get("failed"):
                failed.append({"unit": path.stem, "reason": u["failed"]})
            if unit[0] == "drr":
                phases = {ph: nan_metrics for ph in PHASES} if u.get("failed") else u["phases"]
                for ph, met in phases.items():
                    if not u.get("failed"):
                        note_missing(path.stem, ph, met)
                    for k in METRICS:
                        drr.setdefault(u["object"], {}).setdefault(ph, {}).setdefault(k, []).append(float(met[k]))
                corrupt_runs = u.get("corrupt", {})
                if u.get("failed") and self.cfg.corrupt:
                    corrupt_runs = {f"{kind}_{finger}": nan_metrics for finger in range(3) for kind in ("augmented", "plain")}
                for key, met in corrupt_runs.items():
                    kind = key.split("_")[0]
                    if not u.get("failed"):
                        note_missing(path.stem, f"corrupt {key}", met, ("time_in_fc", "shakiness"))
                    for k in ("time_in_fc", "shakiness"):
                        corrupt.setdefault(kind, {}).setdefault(k, []).append(float(met[k]))
                        corrupt.setdefault(f"{kind}_finger{key.split('_')[1]}", {}).setdefault(k, []).append(float(met[k]))
            else:
                pair = f"{u['from']}->{u['to']}"
                for ph in ("Omega2A", "Omega1BA"):
                    met = nan_metrics if u.get("failed") else u[ph]
                    if not u.get("failed"):
                        note_missing(path.stem, ph, met)
                    for k in METRICS:
                        reuse.setdefault(pair, {}).setdefault(ph, {}).setdefault(k, []).append(float(met[k]))
        # Ω1^B from scratch for the reuse table.
        for pair in list(reuse):
            b = pair.split("->")[1]
            if b in drr:
                reuse[pair]["Omega1B"] = drr[b]["Omega1"]
        return {"drr": drr, "reuse": reuse, "corrupt": corrupt, "fallbacks": fallbacks, "failed": failed, "missing": missing}


def _ms(vals: list[float]) -> tuple[float, float, int, int]:
    """Mean and sample std of the finite values, with their count and the count of all values
    (NaNs are repetitions without a value: counted, never averaged)."""
    v = np.asarray(vals, dtype=float)
    total = int(v.size)
    v = v[np.isfinite(v)]
    if v.size == 0:
        return float("nan"), float("nan"), 0, total
    return float(v.mean()), (float(v.std(ddof=1)) if v.size > 1 else 0.0), int(v.size), total


def _fmt(vals: list[float], metric: str) -> str:
    """``mean ± std``; with ``(n = k of N)`` appended when N − k repetitions have no value."""
    m, s, n, total = _ms(vals)
    if n == 0:
        return f"n/a (n = 0 of {total})" if total else "n/a"
    d = 2 if metric in ("shakiness",) else 1
    return f"{m:.{d}f} ± {s:.{d}f}" + (f" (n = {n} of {total})" if n < total else "")


NO_VALUE_NOTE = ("A trial with no sample within the model has range of motion 0 (no usable motion); its contact error "
                 "and shakiness have no value. A cell marked (n = k of N) averages the k repetitions with a value; "
                 "the others are listed below the tables.")
"""Note under the Table 1/2 titles: how repetitions without a value enter the cells."""


def format_tables(results: dict) -> str:
    """Markdown tables shaped like the paper's Tables 1 and 2 and the Fig. 12 summary, then the
    statistical checks of :func:`~softact.rigid.grasp.stats.study_checks`."""
    lines: list[str] = []
    drr = results["drr"]
    if drr:
        lines += ["### Table 1 — refinement (mean ± std over repetitions)", "", NO_VALUE_NOTE, ""]
        lines += ["| | " + " | ".join(PHASES) + " |", "|---" * (len(PHASES) + 1) + "|"]
        for metric in METRICS:
            lines.append(f"| **{LABELS[metric]}** |" + " |" * len(PHASES))
            for obj in drr:
                lines.append(f"| {obj} | " + " | ".join(_fmt(drr[obj].get(ph, {}).get(metric, []), metric) for ph in PHASES) + " |")
            allv = {ph: sum((drr[o].get(ph, {}).get(metric, []) for o in drr), []) for ph in PHASES}
            lines.append("| average | " + " | ".join(_fmt(allv[ph], metric) for ph in PHASES) + " |")
        lines.append("")
    reuse = results["reuse"]
    if reuse:
        cols = ("Omega2A", "Omega1BA", "Omega1B")
        lines += ["### Table 2 — reuse A → B (mean ± std over repetitions)", "", NO_VALUE_NOTE, ""]
        lines += ["| A → B | Ω2^A on B | Ω1^{B←A} | Ω1^B (scratch) |", "|---|---|---|---|"]
        for metric in METRICS:
            lines.append(f"| **{LABELS[metric]}** | | | |")
            for pair in reuse:
                lines.append(f"| {pair} | " + " | ".join(_fmt(reuse[pair].get(c, {}).get(metric, []), metric) for c in cols) + " |")
        lines.append("")
    corrupt = results["corrupt"]
    if corrupt:
        lines += ["### Corrupted fingertip — augmented vs plain Ω2 (mean ± std over objects × fingers × repetitions)", ""]
        lines += ["| model | time in force closure (%) | shakiness (deg/s) |", "|---|---|---|"]
        for kind in sorted(corrupt):
            lines.append(f"| {kind} | {_fmt(corrupt[kind]['time_in_fc'], 'time_in_fc')} | {_fmt(corrupt[kind]['shakiness'], 'shakiness')} |")
        lines.append("")
    failed = results.get("failed", [])
    if failed:
        lines += [f"Failed units (stored as failed; every metric of their repetition has no value): {len(failed)} — "
                  + "; ".join(f"{f['unit']} ({f['reason']})" for f in failed), ""]
    missing = results.get("missing", [])
    if missing:
        lines += [f"Trials with metrics without a value (no sample within the model, or too few for shakiness; "
                  f"range of motion counts 0 when none was kept): {len(missing)} — "
                  + ", ".join(f"{m['unit']} {m['phase']} ({', '.join(m['metrics'])}; kept {100.0 * m['kept']:.1f} %)" for m in missing), ""]
    fallbacks = results.get("fallbacks", [])
    if fallbacks:
        lines += [f"Refinement fits with too few valid samples (object lost), which kept the previous model: {len(fallbacks)} — "
                  + ", ".join(f"{fb['unit']} {fb['phase']} ({fb['valid']}/{fb['samples']} valid)" for fb in fallbacks), ""]
    else:
        lines += ["Every refinement fit had enough valid samples (no fallback to the previous model).", ""]
    checks = format_checks(study_checks(results))
    if checks:
        lines.append(checks)
    return "\n".join(lines)


def plot_results(results: dict, out: Path) -> list[Path]:
    """Bar plots of the averages per phase (Fig. 9 / Fig. 10 / Fig. 12 style), PNG files in ``out``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from softact.fileio import atomic_path

    paths: list[Path] = []
    groups = (("refinement.png", results["drr"], PHASES), ("reuse.png", results["reuse"], ("Omega2A", "Omega1BA", "Omega1B")))
    for fname, table, cols in groups:
        if not table:
            continue
        fig, axes = plt.subplots(1, len(METRICS), figsize=(3.0 * len(METRICS), 3.2))
        for ax, metric in zip(axes, METRICS):
            stats = [_ms(sum((table[r].get(c, {}).get(metric, []) for r in table), []))[:2] for c in cols]
            ax.bar(range(len(cols)), [m for m, _ in stats], yerr=[s for _, s in stats], color="tab:blue", alpha=0.8, capsize=3)
            ax.set_xticks(range(len(cols)))
            ax.set_xticklabels(cols, rotation=45, fontsize=7)
            ax.set_title(LABELS[metric], fontsize=7)
        fig.tight_layout()
        with atomic_path(out / fname) as tmp:
            fig.savefig(tmp, dpi=110)
        plt.close(fig)
        paths.append(out / fname)
    if results["corrupt"]:
        kinds = [k for k in ("augmented", "plain") if k in results["corrupt"]]
        fig, axes = plt.subplots(1, 2, figsize=(6, 3))
        for ax, metric in zip(axes, ("time_in_fc", "shakiness")):
            stats = [_ms(results["corrupt"][k][metric])[:2] for k in kinds]
            ax.bar(kinds, [m for m, _ in stats], yerr=[s for _, s in stats], color=["tab:green", "tab:red"][: len(kinds)], capsize=3)
            ax.set_title(LABELS[metric], fontsize=8)
        fig.tight_layout()
        with atomic_path(out / "corrupted_finger.png") as tmp:
            fig.savefig(tmp, dpi=110)
        plt.close(fig)
        paths.append(out / "corrupted_finger.png")
    return paths


DOC_BEGIN = "<!-- grasp-study:begin -->"
DOC_END = "<!-- grasp-study:end -->"


def check_docs_markers(doc: Path) -> str:
    """The text of ``doc`` (or a stub holding only the markers when it does not exist yet), after checking
    that it can take the study tables; ``grasp study --docs`` calls it before running any unit.

    Raises:
        InputError: ``doc`` is unreadable, is not UTF-8 text, or lacks the markers
            (both, ``DOC_BEGIN`` first).
    """
    from softact.errors import InputError

    if not doc.exists():
        return f"{DOC_BEGIN}\n{DOC_END}\n"
    try:
        text = doc.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"--docs {doc}: cannot read it as UTF-8 markdown ({exc})") from exc
    if DOC_BEGIN not in text or DOC_END not in text or text.index(DOC_BEGIN) > text.index(DOC_END):
        raise InputError(f"--docs {doc}: missing the markers {DOC_BEGIN} / {DOC_END} (both needed, in that order) "
                         "between which the study tables go")
    return text


def write_docs_tables(doc: Path, out: Path, results: dict) -> None:
    """Put the study tables (and links to its plots) between the study markers of ``doc``.

    Raises:
        InputError: The markers are missing from ``doc`` (:func:`check_docs_markers`).
    """
    text = check_docs_markers(doc)
    cfg = json.loads((out / "config.json").read_text())
    body = f"Generated by `softact grasp study` into `{out}` (config: `{out / 'config.json'}`; learning: " + json.dumps({k: cfg["learning"][k] for k in ("demo_duration", "correction_duration", "eval_duration")}) + ").\n\n" + format_tables(results)
    head, rest = text.split(DOC_BEGIN, 1)
    _, tail = rest.split(DOC_END, 1)
    write_text_atomic(doc, head + DOC_BEGIN + "\n" + body + "\n" + DOC_END + tail)
