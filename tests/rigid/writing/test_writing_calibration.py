"""Tests of taxel calibration (LM fit with dead zone, CSV errors) and CMA-ES joint-gain fitting."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from softact.errors import InputError
from softact.rigid.writing.calibration import (
    fit_taxel,
    inverse_curve,
    curve,
    load_calibration,
    read_calibration_csv,
    save_calibration,
    synthetic_calibration_data,
)
from softact.rigid.writing.joints import simulate_joint
from softact.rigid.writing.sysid import JointRecording, SysIdConfig, excitation_targets, fit_gains, load_recording


def test_inverse_curve_inverts_curve_above_the_dead_zone() -> None:
    """inverse_curve is the inverse of curve above c and zero inside the dead zone."""
    f = np.linspace(0.2, 1.0, 9)
    v = inverse_curve(f, 0.1, 1.08, 0.16)
    np.testing.assert_allclose(curve(v, 0.1, 1.08, 0.16), f, rtol=1e-12)
    assert inverse_curve(np.array([0.1]), 0.1, 1.08, 0.16)[0] == 0.0


def test_fit_recovers_known_parameters_with_outliers(rng: np.random.Generator) -> None:
    """Noisy presses with outliers give back a, b, c of the paper's taxel 71, and the dead zone helps."""
    v, f = synthetic_calibration_data(rng, 0.1, 1.08, 0.16, n=80, noise=0.004, outliers=4)
    fit = fit_taxel(v, f, taxel=71)
    assert abs(fit.a - 0.1) < 0.01 and abs(fit.b - 1.08) < 0.02 and abs(fit.c - 0.16) < 0.01
    assert fit.num_outliers >= 4
    assert fit.error_pct < 1.0 < fit.error_pct_nodz


def _write_csv(path: Path, rows: list[str]) -> Path:
    path.write_text("taxel,voltage,force\n" + "\n".join(rows) + "\n", encoding="utf-8")
    return path


def test_csv_errors_name_file_column_and_row(tmp_path: Path) -> None:
    """Bad CSVs raise InputError naming the file, the column and the row."""
    bad = _write_csv(tmp_path / "bad.csv", ["0,100,0.5", "0,abc,0.6"])
    with pytest.raises(InputError, match=r"bad\.csv: row 3, column 'voltage'"):
        read_calibration_csv(bad)
    neg = _write_csv(tmp_path / "neg.csv", ["0,100,-0.5"])
    with pytest.raises(InputError, match=r"row 2, column 'force'"):
        read_calibration_csv(neg)
    nocol = tmp_path / "nocol.csv"
    nocol.write_text("taxel,volt,force\n0,1,1\n", encoding="utf-8")
    with pytest.raises(InputError, match="missing column 'voltage'"):
        read_calibration_csv(nocol)
    few = _write_csv(tmp_path / "few.csv", ["3,100,0.5", "3,200,0.6"])
    with pytest.raises(InputError, match="taxel 3"):
        read_calibration_csv(few)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_synth_data_calibrates_without_range_warning(tmp_path: Path, seed: int, caplog: pytest.LogCaptureFixture) -> None:
    """The CSV of `writing synth-data` stays within the 2.5 N calibrated range: read_calibration_csv does not warn."""
    from softact.rigid.writing.synthetic import write_synthetic_data

    write_synthetic_data(tmp_path, seed=seed)
    with caplog.at_level("WARNING", logger="softact"):
        data = read_calibration_csv(tmp_path / "calibration.csv")
    assert not [r for r in caplog.records if "calibrated range" in r.getMessage()]
    forces = np.concatenate([f for _, f in data.values()])
    assert forces.max() <= 2.5 and forces.max() > 2.4  # the presses still reach the top of the range


def test_synthetic_presses_stay_in_range(rng: np.random.Generator) -> None:
    """With large reading noise every synthetic force reading still lies in [0, 2.5] N and the presses span it."""
    v, f = synthetic_calibration_data(rng, 0.1, 1.08, 0.16, n=2000, noise=0.05)
    assert f.min() >= 0.0 and f.max() <= 2.5
    assert np.quantile(f, 0.95) > 2.3 and v.shape == f.shape


def test_calibration_file_roundtrip(tmp_path: Path, rng: np.random.Generator) -> None:
    """A saved calibration loads back with the same parameters."""
    v, f = synthetic_calibration_data(rng, 0.2, 0.9, 0.05, n=40)
    fit = fit_taxel(v, f, taxel=2)
    path = save_calibration(tmp_path / "cal.json", [fit])
    cal = load_calibration(path)
    assert cal.taxels.tolist() == [2]
    np.testing.assert_allclose([cal.a[0], cal.b[0], cal.c[0]], [fit.a, fit.b, fit.c])


def test_cmaes_recovers_gains_used_to_generate_a_trajectory(rng: np.random.Generator) -> None:
    """CMA-ES with the Table C1 settings recovers the Table C2 gains of F0_MPP and F1_MPP within 5 %."""
    cfg = SysIdConfig()
    dt, n = 0.005, 400
    targets = excitation_targets(rng, n, 2, dt)
    truth = [(26.27, 2.37), (49.32, 3.96)]
    measured = np.stack(
        [simulate_joint(targets[:, j], 0.0, np.array([kp]), np.array([kd]), cfg.joint_inertia, dt, cfg.substeps)[:, 0] for j, (kp, kd) in enumerate(truth)],
        axis=1,
    ) + rng.normal(0.0, 1e-3, (n, 2))
    fits = fit_gains(JointRecording(t=dt * np.arange(n), target=targets, measured=measured, joint_names=("F0_MPP", "F1_MPP")), cfg)
    for fit, (kp, kd) in zip(fits, truth):
        assert abs(fit.kp - kp) / kp < 0.05 and abs(fit.kd - kd) / kd < 0.05
        assert fit.rms_error < 2e-3


def test_recording_errors_name_the_key(tmp_path: Path) -> None:
    """A recording with a wrongly shaped key is rejected naming that key."""
    p = tmp_path / "rec.npz"
    np.savez(p, t=np.arange(10) * 0.01, target=np.zeros((10, 6)), measured=np.zeros((9, 6)))
    with pytest.raises(InputError, match="'measured'"):
        load_recording(p)
    np.savez(p, t=np.array([0.0, 0.1, 0.3, 0.4]), target=np.zeros((4, 1)), measured=np.zeros((4, 1)))
    with pytest.raises(InputError, match="uniformly"):
        load_recording(p)


def test_calibration_file_with_repeated_taxel_is_rejected(tmp_path: Path) -> None:
    """A calibration file listing a taxel twice is rejected naming the file and the id."""
    p = tmp_path / "dup.json"
    entry = {"taxel": 9, "a": 0.1, "b": 1.0, "c": 0.1}
    p.write_text(json.dumps({"format": "softact-taxel-calibration/1", "taxels": [entry, {**entry, "taxel": 3}, entry]}), encoding="utf-8")
    with pytest.raises(InputError, match=r"dup\.json: taxel ids repeated: \[9\]"):
        load_calibration(p)


def test_csv_force_above_the_calibrated_range_warns(tmp_path: Path, caplog: pytest.LogCaptureFixture) -> None:
    """Forces above 2.5 N (the calibration range, not a sensor limit) are kept with a warning naming file, row and unit."""
    rows = ["4,100,0.5", "4,2000,1.0", "4,9000,2.7", "4,9500,2.9", "4,3000,1.5"]
    path = _write_csv(tmp_path / "hi.csv", rows)
    with caplog.at_level("WARNING", logger="softact.rigid.writing.calibration"):
        data = read_calibration_csv(path)
    assert data[4][1].max() == pytest.approx(2.9)
    msgs = [r.getMessage() for r in caplog.records if r.levelname == "WARNING"]
    assert len(msgs) == 1 and "hi.csv" in msgs[0] and "2 row(s) above the 2.5 N" in msgs[0] and "row 4, 2.7 N" in msgs[0]
    caplog.clear()
    with caplog.at_level("WARNING", logger="softact.rigid.writing.calibration"):
        read_calibration_csv(_write_csv(tmp_path / "ok.csv", ["4,100,0.5", "4,2000,1.0", "4,9000,2.5", "4,3000,1.5"]))
    assert not caplog.records


def test_outlier_cut_is_centred_on_the_median_residual() -> None:
    """Residuals sharing a 0.05 offset keep all but the two far points: the cut is |r − median|, like the MAD scale."""
    from softact.rigid.writing.calibration import robust_inliers

    rng = np.random.default_rng(0)
    r = 0.05 + 0.003 * rng.standard_normal(40)
    r[[3, 17]] = [0.2, -0.12]
    keep = robust_inliers(r, np.ones(40, bool), 3.5)
    assert (~keep).nonzero()[0].tolist() == [3, 17]
    # Same spread about zero: the same points go.
    np.testing.assert_array_equal(robust_inliers(r - np.median(r), np.ones(40, bool), 3.5), keep)


def test_non_monotone_csv_is_an_input_error_naming_the_taxel(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """A taxel whose force falls as voltage rises is rejected (exit 2, taxel and file named) instead of writing a = -1601 that load_calibration refuses."""
    from softact.cli import main

    rng = np.random.default_rng(0)
    v = rng.uniform(1000, 7000, 20).round()
    f = 2.5 - 2.8e-4 * v + 0.005 * rng.standard_normal(20)
    csv = tmp_path / "weird.csv"
    csv.write_text("taxel,voltage,force\n" + "".join(f"5,{a:.0f},{b:.4f}\n" for a, b in zip(v, f)), encoding="utf-8")
    with pytest.raises(InputError, match=r"^taxel 5: .*a > 0"):
        fit_taxel(v, f, taxel=5)
    out = tmp_path / "weird.json"
    assert main(["writing", "calibrate", str(csv), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "weird.csv" in err and "taxel 5" in err and "does not rise with voltage" in err and not out.exists()


def test_calibrate_and_sysid_write_their_settings_beside_the_output(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """calibrate --out cal.json writes cal.config.json (outlier_sigma) and sysid --out gains.json writes gains.config.json (seed, tol)."""
    from softact.cli import main

    rng = np.random.default_rng(1)
    v, f = synthetic_calibration_data(rng, 0.3, 0.9, 0.05, n=30)
    csv = tmp_path / "cal.csv"
    csv.write_text("taxel,voltage,force\n" + "".join(f"3,{a:.0f},{b:.5f}\n" for a, b in zip(v, f)), encoding="utf-8")
    assert main(["writing", "calibrate", str(csv), "--out", str(tmp_path / "cal.json"), "--outlier-sigma", "4.0"]) == 0
    cal = json.loads((tmp_path / "cal.config.json").read_text())
    assert cal["outlier_sigma"] == 4.0 and cal["data"] == str(csv) and cal["max_rounds"] == 3
    dt = 0.01
    target = excitation_targets(rng, 120, 1, dt)
    np.savez(tmp_path / "rec.npz", t=np.arange(120) * dt, target=target, measured=simulate_joint(target[:, 0], 0.0, np.array([20.0]), np.array([1.0]), 0.01, dt, 5))
    assert main(["writing", "sysid", str(tmp_path / "rec.npz"), "--out", str(tmp_path / "gains.json"), "--set", "max_iterations=3", "--set", "seed=7"]) == 0
    sysid = json.loads((tmp_path / "gains.config.json").read_text())
    assert sysid["config"]["seed"] == 7 and sysid["config"]["tol"] == 0.05 and sysid["command"] == "writing sysid"
    assert sysid["overrides"] == ["max_iterations=3", "seed=7"] and (tmp_path / "gains.json").exists()
