"""Statistical checks of the study shapes on synthetic samples with known effects."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats

from softact.rigid.grasp.stats import noninferior, paired_greater, ratio_near, study_checks, two_way_anova


def test_paired_greater_detects_a_shift_and_matches_the_t_formula(rng: np.random.Generator) -> None:
    """A +1 shift on 12 pairs is significant; p and the lower bound follow t = mean/(sd/√n); zero-mean noise is not."""
    before = rng.normal(5.0, 1.0, 12)
    after = before + 1.0 + rng.normal(0.0, 0.3, 12)
    r = paired_greater(after, before)
    d = after - before
    t = d.mean() / (d.std(ddof=1) / np.sqrt(12))
    assert r["p_t"] == pytest.approx(stats.t.sf(t, 11), rel=1e-9)
    assert r["ci_low"] == pytest.approx(d.mean() - stats.t.ppf(0.95, 11) * d.std(ddof=1) / np.sqrt(12), rel=1e-9)
    assert r["p_t"] < 1e-4 and r["p_wilcoxon"] < 0.01
    null = paired_greater(before + rng.normal(0.0, 0.3, 12), before)
    assert null["p_t"] > 0.01


def test_noninferior_and_ratio_near_verdicts(rng: np.random.Generator) -> None:
    """Equal force-closure times are non-inferior, a 10-point drop is not; equal ranges are near, doubled ones "above", halved ones not near."""
    fc = np.full(12, 100.0)
    assert noninferior(fc, fc)["holds"] == 1.0
    assert noninferior(fc - 10.0 + rng.normal(0, 1, 12), fc)["holds"] == 0.0
    a = rng.normal(40.0, 2.0, 9)
    b = rng.normal(40.0, 2.0, 9)
    near = ratio_near(a, b)
    assert near["holds"] == 1.0 and near["above"] == 0.0 and near["ci_low"] < 1.0 < near["ci_high"]
    double = ratio_near(2.0 * a, b)
    assert double["holds"] == 1.0 and double["above"] == 1.0
    assert ratio_near(0.5 * a, b)["holds"] == 0.0


def test_study_checks_on_synthetic_results() -> None:
    """Growing ranges, flat closure, lower self-demo error and matching reuse give "holds"; flat ranges give "not shown"."""
    rng = np.random.default_rng(1)
    grow = {"Omega0": 5.0, "Omega1~": 8.0, "Omega1": 10.0, "Omega2~": 12.0, "Omega2": 15.0}
    err = {"Omega0": 10.0, "Omega1~": 15.0, "Omega1": 8.0, "Omega2~": 14.0, "Omega2": 7.0}

    def phase(ph: str, flat: bool) -> dict[str, list[float]]:
        out = {f"rom_{g}": list((5.0 if flat else grow[ph]) + rng.normal(0, 0.5, 3)) for g in ("thumb_opposition", "thumb", "index", "middle")}
        return out | {"time_in_fc": [100.0] * 3, "contact_error": list(err[ph] + rng.normal(0, 0.5, 3)), "shakiness": [0.1] * 3}

    results = {"drr": {o: {ph: phase(ph, o == "ruler") for ph in grow} for o in ("box", "small_can")}, "reuse": {}, "corrupt": {}}
    rows = {(r["claim"], r["comparison"]): r["verdict"] for r in study_checks(results)}
    assert rows[("range of motion grows (index)", "Omega1 > Omega0")] == "holds"
    assert rows[("self-demonstration beats correction-only on contact error", "Omega2 < Omega2~")] == "holds"
    assert rows[("time in force closure does not drop", "Omega2 vs Omega0 (margin 5 pp)")] == "holds"
    flat = {"drr": {o: {ph: phase(ph, True) for ph in grow} for o in ("box", "small_can")}, "reuse": {}, "corrupt": {}}
    rows = {(r["claim"], r["comparison"]): r["verdict"] for r in study_checks(flat)}
    assert rows[("range of motion grows (index)", "Omega1 > Omega0")] == "not shown"


def test_two_way_anova_matches_nested_least_squares(rng: np.random.Generator) -> None:
    """The phase p-value equals the F-test of nested dummy-coded regressions; with one object it is one-way ANOVA."""
    groups = [(rng.normal(m, 1.0, 3), rng.normal(m + 1.5, 1.0, 3)) for m in (2.0, 5.0, 3.0, 8.0)]
    y = np.concatenate([np.concatenate(g) for g in groups])
    obj = np.repeat(np.arange(4), 6)
    ph = np.tile(np.repeat([0, 1], 3), 4)
    o = (obj[:, None] == np.arange(4)[None, :]).astype(float)
    full = np.hstack([o, o * ph[:, None]])  # a cell mean per (object, phase)
    reduced = np.hstack([o, ph[:, None]])  # additive model
    no_phase = o

    def rss(x: np.ndarray) -> float:
        beta = np.linalg.lstsq(x, y, rcond=None)[0]
        return float(((y - x @ beta) ** 2).sum())

    df_err = 24 - 8
    f_phase = (rss(no_phase) - rss(reduced)) / (rss(full) / df_err)
    assert two_way_anova(groups)["p_phase"] == pytest.approx(stats.f.sf(f_phase, 1, df_err), rel=1e-9)
    one = two_way_anova(groups[:1])
    assert one["p_phase"] == pytest.approx(stats.f_oneway(*groups[0]).pvalue, rel=1e-9)
    assert np.isnan(two_way_anova([(np.ones(3), np.ones(2))])["p_phase"])  # unbalanced
