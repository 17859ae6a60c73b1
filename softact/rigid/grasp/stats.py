"""Statistical checks of the study's expected shapes (paired over (object, repetition) units).

Each check compares two phases on the same units (every DRR unit gives all five phases, every reuse
unit its two models), so the tests are paired:

* **grows** (range of motion over refinement, Ω0 → Ω1 → Ω2): one-sided paired t-test and Wilcoxon
  signed-rank test of ``later − earlier > 0``.
* **beats** (contact error of Ω_i against the correction-only Ω̃_i): one-sided paired tests of
  ``Ω̃_i − Ω_i > 0``.
* **does not drop** (time in force closure): non-inferiority. The claim holds when the upper end of
  the one-sided 95 % t-confidence bound on the mean drop ``earlier − later`` stays below the margin
  (``NONINFERIORITY_MARGIN`` percentage points); with no variance at all (e.g. 100 % everywhere)
  the bound is the mean drop itself.
* **near** (reuse Ω1^{B←A}, and the immediate reuse Ω2^A, against Ω1^B from scratch, range summed
  over the four groups): these come from separate developments, so the comparison is unpaired:
  the ratio of means with a bootstrap 95 % interval (each sample resampled on its own) and a
  two-sided Welch t-test. The paper reads "reached" as similar or larger (its UR models exceed
  the scratch ones, significantly for thumb opposition), so the claim holds when the interval's
  lower end is at least ``NEAR_RATIO[0]`` = 3/4 (my threshold: the paper gives none); an interval
  entirely above ``NEAR_RATIO[1]`` is flagged as "above".

The grows/beats rows also give the paper's own test: a two-way ANOVA (object × phase) on the pair
of phases, p of the phase factor (:func:`two_way_anova`).

**Repetitions without a value.** A metric with no value in a repetition (contact error or
shakiness of a trial with no sample within the model, every metric of a failed unit) is NaN. The
tests cannot use it, but it is not dropped silently: every row carries ``n`` (the pairs or samples
used) and ``n_total`` (all of them), :func:`format_checks` prints ``n of n_total`` and the verdict
says how many were left out (``"holds on 2 of 3 (1 without a value)"``). Range of motion has a value
in every trial that ran (0 when nothing was within the model, see
:func:`~softact.rigid.grasp.metrics.range_of_motion`), so such a trial counts against the range checks.

The paper (Sauser et al. 2012) reports ANOVA/t-tests on its iCub data; these checks use the same
paired logic on the simulated units. With 3 repetitions × 4 objects, n = 12 per refinement check
and n = 9 per reuse check, so only large effects reach significance.
"""

from __future__ import annotations

import numpy as np

from softact.errors import InputError

ALPHA = 0.05
"""Significance level of every check."""
NONINFERIORITY_MARGIN = 5.0
"""Largest mean drop in time in force closure that still counts as "does not drop", percentage points."""
NEAR_RATIO = (0.75, 1.333)
"""Band for the ratio of reuse to scratch ranges that counts as "near"."""


def paired_greater(later: np.ndarray, earlier: np.ndarray) -> dict[str, float]:
    """One-sided paired tests of ``mean(later − earlier) > 0``.

    Args:
        later, earlier: ``(n,)`` paired samples (NaNs drop the pair).

    Returns:
        ``n`` (pairs used), ``n_total`` (all pairs, those with a NaN included), ``mean_diff``,
        ``ci_low`` (one-sided 95 % lower t-bound on the mean difference), ``p_t`` (paired t-test)
        and ``p_wilcoxon`` (signed-rank; NaN when every difference is 0).
    """
    from scipy import stats

    d = _diffs(later, earlier)
    n = d.size
    out = {"n": float(n), "n_total": float(np.asarray(later).size), "mean_diff": float(d.mean()) if n else float("nan")}
    if n < 2:
        return out | {"ci_low": float("nan"), "p_t": float("nan"), "p_wilcoxon": float("nan")}
    sd = float(d.std(ddof=1))
    if sd == 0.0:
        p_t = 0.0 if d.mean() > 0 else 1.0
        ci_low = float(d.mean())
    else:
        p_t = float(stats.ttest_1samp(d, 0.0, alternative="greater").pvalue)
        ci_low = float(d.mean() - stats.t.ppf(1 - ALPHA, n - 1) * sd / np.sqrt(n))
    p_w = float(stats.wilcoxon(d, alternative="greater").pvalue) if np.any(d != 0) else float("nan")
    return out | {"ci_low": ci_low, "p_t": p_t, "p_wilcoxon": p_w}


def noninferior(later: np.ndarray, earlier: np.ndarray, margin: float = NONINFERIORITY_MARGIN) -> dict[str, float]:
    """Non-inferiority of ``later`` to ``earlier``: the upper 95 % t-bound on ``mean(earlier − later)`` below ``margin``.

    Returns:
        ``n`` (pairs used), ``n_total`` (all pairs), ``mean_drop``, ``drop_upper`` (one-sided 95 %
        upper bound), ``margin`` and ``holds`` (1.0 or 0.0).
    """
    from scipy import stats

    d = _diffs(earlier, later)
    n = d.size
    total = float(np.asarray(later).size)
    if n == 0:
        return {"n": 0.0, "n_total": total, "mean_drop": float("nan"), "drop_upper": float("nan"), "margin": margin, "holds": 0.0}
    sd = float(d.std(ddof=1)) if n > 1 else 0.0
    upper = float(d.mean() + (stats.t.ppf(1 - ALPHA, n - 1) * sd / np.sqrt(n) if n > 1 and sd > 0 else 0.0))
    return {"n": float(n), "n_total": total, "mean_drop": float(d.mean()), "drop_upper": upper, "margin": margin, "holds": float(upper < margin)}


def ratio_near(a: np.ndarray, b: np.ndarray, *, band: tuple[float, float] = NEAR_RATIO, resamples: int = 4000, seed: int = 0) -> dict[str, float]:
    """Ratio ``mean(a) / mean(b)`` of two independent positive samples with a bootstrap 95 % interval.

    NaNs (samples without a value) are left out of the ratio and counted: ``n_total`` minus ``n``.

    Returns:
        ``n`` (finite samples of ``a``), ``n_total`` (all samples of ``a``), ``n_ref`` and
        ``n_ref_total`` (the same for ``b``), ``ratio``, ``ci_low``, ``ci_high``, ``p_t``
        (two-sided Welch t-test of the means) and ``holds`` (1.0 when the interval's lower end
        reaches ``band[0]``: ``a`` is at least near ``b``; ``band[1]`` is reported as ``above`` =
        1.0 when the whole interval exceeds it).
    """
    from scipy import stats

    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    n_a, n_b = a.size, b.size
    a, b = a[np.isfinite(a)], b[np.isfinite(b)]
    counts = {"n_total": float(n_a), "n_ref": float(b.size), "n_ref_total": float(n_b)}
    if a.size < 2 or b.size < 2 or b.mean() <= 0:
        return {"n": float(a.size), **counts, "ratio": float("nan"), "ci_low": float("nan"), "ci_high": float("nan"), "p_t": float("nan"), "holds": 0.0, "above": 0.0}
    rng = np.random.default_rng(seed)
    boot = a[rng.integers(0, a.size, size=(resamples, a.size))].mean(axis=1) / np.maximum(b[rng.integers(0, b.size, size=(resamples, b.size))].mean(axis=1), 1e-12)
    lo, hi = (float(v) for v in np.quantile(boot, [ALPHA / 2, 1 - ALPHA / 2]))
    if a.std() > 0 or b.std() > 0:
        p_t = float(stats.ttest_ind(a, b, equal_var=False).pvalue)
    else:
        p_t = 1.0 if a.mean() == b.mean() else 0.0
    return {"n": float(a.size), **counts, "ratio": float(a.mean() / b.mean()), "ci_low": lo, "ci_high": hi, "p_t": p_t, "holds": float(lo >= band[0]), "above": float(lo > band[1])}


def two_way_anova(groups: list[tuple[np.ndarray, np.ndarray]]) -> dict[str, float]:
    """Two-way ANOVA with factors *object* and *phase* (two levels), as in the paper (footnote 16).

    Args:
        groups: One ``(phase_a, phase_b)`` pair of sample arrays per object; balanced (every array
            the same length r ≥ 2) after NaNs are dropped.

    Returns:
        ``p_phase``, ``p_object``, ``p_interaction`` (F-tests against the within-cell variance);
        NaN for an unbalanced or degenerate design.
    """
    from scipy import stats

    cells = [[np.asarray(x, dtype=float)[np.isfinite(x)] for x in pair] for pair in groups]
    sizes = {c.size for pair in cells for c in pair}
    nan = {"p_phase": float("nan"), "p_object": float("nan"), "p_interaction": float("nan")}
    if len(sizes) != 1 or min(sizes) < 2 or not cells:
        return nan
    r = sizes.pop()
    y = np.array(cells)  # (objects a, phases 2, reps r)
    a, b = y.shape[0], y.shape[1]
    grand = y.mean()
    m_obj, m_ph, m_cell = y.mean(axis=(1, 2)), y.mean(axis=(0, 2)), y.mean(axis=2)
    ss_obj = b * r * ((m_obj - grand) ** 2).sum()
    ss_ph = a * r * ((m_ph - grand) ** 2).sum()
    ss_int = r * ((m_cell - m_obj[:, None] - m_ph[None, :] + grand) ** 2).sum()
    ss_err = ((y - m_cell[..., None]) ** 2).sum()
    df_err = a * b * (r - 1)
    if ss_err <= 0:
        return nan
    mse = ss_err / df_err

    def p(ss: float, df: int) -> float:
        return float(stats.f.sf((ss / df) / mse, df, df_err)) if df > 0 else float("nan")

    return {"p_phase": p(ss_ph, b - 1), "p_object": p(ss_obj, a - 1), "p_interaction": p(ss_int, (a - 1) * (b - 1))}


def study_checks(results: dict) -> list[dict]:
    """The expected shapes of the issue tested on a study's aggregated results (see module docstring).

    Args:
        results: ``Study.collect()`` output: ``drr[obj][phase][metric]`` lists in unit order,
            ``reuse[pair][model][metric]`` and ``corrupt[kind][metric]``.

    Returns:
        Rows with ``claim``, ``comparison``, ``kind`` (``grows``/``beats``/``noninferior``/``near``)
        and the numbers of :func:`paired_greater`, :func:`noninferior` or :func:`ratio_near`, plus
        ``verdict`` (``"holds"`` or ``"not shown"``, ``" (above)"`` for a ratio entirely above the
        band, then how many samples had no value and were left out, if any: see :func:`_verdict`).
    """
    from softact.rigid.grasp.metrics import GROUPS

    drr = results.get("drr", {})
    objs = sorted(drr)

    def pooled(phase: str, metric: str) -> np.ndarray:
        return np.concatenate([np.asarray(drr[o].get(phase, {}).get(metric, []), dtype=float) for o in objs]) if objs else np.zeros(0)

    def anova(a: str, b: str, metric: str) -> float:
        return two_way_anova([(np.asarray(drr[o].get(a, {}).get(metric, [])), np.asarray(drr[o].get(b, {}).get(metric, []))) for o in objs])["p_phase"]

    rows: list[dict] = []
    if objs:
        for g in GROUPS:
            for a, b in (("Omega0", "Omega1"), ("Omega1", "Omega2")):
                r = paired_greater(pooled(b, f"rom_{g}"), pooled(a, f"rom_{g}")) | {"p_anova": anova(a, b, f"rom_{g}")}
                rows.append({"claim": f"range of motion grows ({g.replace('_', ' ')})", "comparison": f"{b} > {a}", "kind": "grows", **r,
                             "verdict": _verdict(r.get("p_t", 1.0) < ALPHA, r)})
        for a, b in (("Omega0", "Omega1"), ("Omega1", "Omega2"), ("Omega0", "Omega2")):
            r = noninferior(pooled(b, "time_in_fc"), pooled(a, "time_in_fc"))
            rows.append({"claim": "time in force closure does not drop", "comparison": f"{b} vs {a} (margin {r['margin']:.0f} pp)", "kind": "noninferior", **r,
                         "verdict": _verdict(bool(r["holds"]), r)})
        for i in (1, 2):
            r = paired_greater(pooled(f"Omega{i}~", "contact_error"), pooled(f"Omega{i}", "contact_error")) | {"p_anova": anova(f"Omega{i}~", f"Omega{i}", "contact_error")}
            rows.append({"claim": "self-demonstration beats correction-only on contact error", "comparison": f"Omega{i} < Omega{i}~", "kind": "beats", **r,
                         "verdict": _verdict(r.get("p_t", 1.0) < ALPHA, r)})
    reuse = results.get("reuse", {})
    if reuse:
        def summed(d: dict) -> np.ndarray:
            return np.sum([np.asarray(d.get(f"rom_{g}", []), dtype=float) for g in GROUPS], axis=0)

        pairs = [p for p in sorted(reuse) if "Omega1B" in reuse[p] and "Omega1BA" in reuse[p]]
        for model, label in (("Omega1BA", "Omega1^(B<-A)"), ("Omega2A", "Omega2^A on B")):
            for p in pairs + (["all pairs"] if len(pairs) > 1 else []):
                src = pairs if p == "all pairs" else [p]
                a = np.concatenate([summed(reuse[q][model]) for q in src])
                b = np.concatenate([summed(reuse[q]["Omega1B"]) for q in src])
                r = ratio_near(a, b)
                rows.append({"claim": "reuse reaches ranges near Omega1 from scratch", "comparison": f"{p}: {label} / Omega1^B (summed range)", "kind": "near", **r,
                             "verdict": _verdict(bool(r["holds"]), r)})
    corrupt = results.get("corrupt", {})
    if "augmented" in corrupt and "plain" in corrupt:
        r = paired_greater(np.asarray(corrupt["plain"]["shakiness"]), np.asarray(corrupt["augmented"]["shakiness"]))
        rows.append({"claim": "reliability makes a corrupted grasp less shaky", "comparison": "shakiness plain > augmented", "kind": "beats", **r,
                     "verdict": _verdict(r.get("p_t", 1.0) < ALPHA, r)})
        r = noninferior(np.asarray(corrupt["augmented"]["time_in_fc"]), np.asarray(corrupt["plain"]["time_in_fc"]))
        rows.append({"claim": "reliability keeps force closure with a corrupted finger", "comparison": f"augmented vs plain (margin {r['margin']:.0f} pp)", "kind": "noninferior", **r,
                     "verdict": _verdict(bool(r["holds"]), r)})
    return rows


def format_checks(rows: list[dict]) -> str:
    """Markdown table of :func:`study_checks` rows."""
    if not rows:
        return ""

    def f(v: float, d: int = 2) -> str:
        return "n/a" if v is None or not np.isfinite(v) else f"{v:.{d}f}"

    lines = ["### Statistical checks (paired over object × repetition units unless noted)", "",
             "n counts the pairs (or samples) with a value; \"k of N\" means N − k had none (no sample within the model, "
             "or a failed unit) and were left out, which the verdict repeats.", "",
             "| claim | comparison | n | effect | 95 % bound | p (paired t) | p (Wilcoxon) | p (ANOVA, phase) | verdict |", "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        n = int(r["n"])
        if r["kind"] in ("grows", "beats"):
            eff, bound, pw = f"mean diff {f(r['mean_diff'])}", f"≥ {f(r['ci_low'])}", f(r["p_wilcoxon"], 3)
            pt, pa = f(r["p_t"], 3), (f(r["p_anova"], 3) if "p_anova" in r else "")
        elif r["kind"] == "noninferior":
            eff, bound, pt, pw, pa = f"mean drop {f(r['mean_drop'])}", f"≤ {f(r['drop_upper'])}", "", "", ""
        else:
            eff, bound, pt, pw, pa = f"ratio {f(r['ratio'])}", f"[{f(r['ci_low'])}, {f(r['ci_high'])}]", f(r["p_t"], 3) + " (Welch)", "", ""
        total = int(r.get("n_total", n))
        n_col = f"{n} of {total}" if total != n else f"{n}"
        lines.append(f"| {r['claim']} | {r['comparison']} | {n_col} | {eff} | {bound} | {pt} | {pw} | {pa} | {r['verdict']} |")
    lines.append("")
    return "\n".join(lines)


def _diffs(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    if x.shape != y.shape:
        raise InputError(f"paired samples need equal shapes, got {x.shape} and {y.shape}")
    d = x - y
    return d[np.isfinite(d)]


def _verdict(holds: bool, r: dict) -> str:
    """``"holds"`` / ``"not shown"`` (plus ``" (above)"`` for a ratio above the band), followed by how many
    of the check's samples had no value and were left out, so a check never holds silently on fewer
    repetitions than the study ran."""
    text = ("holds" if holds else "not shown") + (" (above)" if r.get("above") else "")
    lost = []
    n, total = int(r["n"]), int(r.get("n_total", r["n"]))
    if total > n:
        lost.append(f"{total - n} of {total} without a value")
    if "n_ref_total" in r and int(r["n_ref_total"]) > int(r["n_ref"]):
        lost.append(f"{int(r['n_ref_total']) - int(r['n_ref'])} of {int(r['n_ref_total'])} reference samples without a value")
    return text + (f" — {'; '.join(lost)}, left out" if lost else "")
