"""Tests of the fingertip tactile model: layout, sensor dynamics, threshold, hold, dead zones."""

from __future__ import annotations

import numpy as np
import pytest

from softact.errors import ConfigError, InputError
from softact.rigid.writing.calibration import TaxelCalibration
from softact.rigid.writing.tactile import (
    TactileConfig,
    TactileProcessor,
    TaxelSensors,
    capsule_penetration,
    taxel_layout,
)


def test_layout_has_128_taxels_on_the_sphere_with_gaps() -> None:
    """128 taxels lie on the pad sphere, neighbours one pitch apart, leaving gaps between hemispheres."""
    cfg = TactileConfig()
    pos, nrm = taxel_layout(cfg)
    assert pos.shape == (128, 3) and nrm.shape == (128, 3)
    np.testing.assert_allclose(np.linalg.norm(pos, axis=1), cfg.pad_radius, rtol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(nrm, axis=1), 1.0, rtol=1e-12)
    d = np.linalg.norm(pos[:, None] - pos[None], axis=-1) + np.eye(128)
    nearest = d.min(axis=1)
    assert np.all(nearest > 2 * cfg.taxel_radius)  # dead zones between hemispheres
    np.testing.assert_allclose(np.median(nearest), cfg.pitch, rtol=0.02)


def test_bad_geometry_names_the_field() -> None:
    """Touching hemispheres (no dead zone) are rejected with the field named."""
    with pytest.raises(ConfigError, match="taxel_radius"):
        TactileConfig(pitch=0.0005, taxel_radius=0.0003)


def test_sensor_step_response_matches_analytic_second_order() -> None:
    """A held unit step follows the closed-form underdamped mass–spring–damper response."""
    cfg = TactileConfig()
    dt = 1e-4
    sensors = TaxelSensors(cfg, (1,), dt)
    m, c, k = cfg.sensor_mass, cfg.sensor_damping, cfg.sensor_stiffness
    wn = np.sqrt(k / m)
    zeta = c / (2 * np.sqrt(k * m))
    wd = wn * np.sqrt(1 - zeta**2)
    out = np.array([sensors.step(np.array([1.0]))[0] for _ in range(400)])
    t = dt * np.arange(1, 401)
    analytic = 1 - np.exp(-zeta * wn * t) * (np.cos(wd * t) + zeta / np.sqrt(1 - zeta**2) * np.sin(wd * t))
    np.testing.assert_allclose(out, analytic, atol=1e-9)


def _frame(proc: TactileProcessor, readings: np.ndarray, pos: np.ndarray, nrm: np.ndarray):
    return proc.process(readings[None], pos[None], nrm[None])


def test_threshold_mean_position_and_vector_sum() -> None:
    """Below-threshold taxels are ignored; position is the mean of active taxels, force their vector sum."""
    cfg = TactileConfig(force_resolution=0.0)
    pos, nrm = taxel_layout(cfg)
    proc = TactileProcessor(cfg, (1,))
    r = np.zeros(128)
    r[[5, 40]] = [0.3, 0.2]
    r[77] = 0.5 * cfg.threshold
    fr = _frame(proc, r, pos, nrm)
    assert fr.in_contact[0] and fr.active[0].sum() == 2
    np.testing.assert_allclose(fr.position[0], (pos[5] + pos[40]) / 2)
    np.testing.assert_allclose(fr.force[0], 0.3 * nrm[5] + 0.2 * nrm[40])
    r2 = np.zeros(128)
    r2[77] = 0.5 * cfg.threshold
    fr2 = _frame(TactileProcessor(cfg, (1,)), r2, pos, nrm)
    assert not fr2.in_contact[0] and fr2.magnitude[0] == 0.0


def test_pressure_centre_is_the_force_weighted_mean() -> None:
    """The centre of pressure weights active taxels by force (the observation's position does not)."""
    cfg = TactileConfig(force_resolution=0.0)
    pos, nrm = taxel_layout(cfg)
    r = np.zeros(128)
    r[[5, 40, 41]] = [0.6, 0.2, 0.2]
    fr = _frame(TactileProcessor(cfg, (1,)), r, pos, nrm)
    np.testing.assert_allclose(fr.pressure_centre[0], (0.6 * pos[5] + 0.2 * pos[40] + 0.2 * pos[41]) / 1.0)
    np.testing.assert_allclose(fr.position[0], (pos[5] + pos[40] + pos[41]) / 3)
    empty = _frame(TactileProcessor(cfg, (1,)), np.zeros(128), pos, nrm)
    np.testing.assert_allclose(empty.pressure_centre, empty.position)


def test_hold_last_valid_position_for_hold_frames() -> None:
    """After contact vanishes the last position is held exactly ``hold_frames`` frames, then dropped."""
    cfg = TactileConfig(hold_frames=20)
    pos, nrm = taxel_layout(cfg)
    proc = TactileProcessor(cfg, (1,))
    r = np.zeros(128)
    r[10] = 0.5
    first = _frame(proc, r, pos, nrm)
    zero = np.zeros(128)
    held = [_frame(proc, zero, pos, nrm) for _ in range(21)]
    for f in held[:20]:
        assert f.valid[0] and not f.in_contact[0]
        np.testing.assert_allclose(f.position[0], first.position[0])
        assert f.magnitude[0] == 0.0
    assert not held[20].valid[0]
    np.testing.assert_allclose(held[20].position[0], 0.0)


def test_quantisation_and_scale() -> None:
    """Forces come out on the quantisation grid times the scale, saturated at the range."""
    cfg = TactileConfig(force_resolution=0.01, force_scale=2.0, force_range=1.0)
    proc = TactileProcessor(cfg, (1,))
    out = proc.condition(np.array([[0.123, 0.456, 3.0]]))
    np.testing.assert_allclose(out, [[0.24, 0.92, 2.0]])


def test_calibrated_dead_zone_silences_small_forces() -> None:
    """With a calibration, forces inside the dead zone read zero and larger ones come back close."""
    cfg = TactileConfig()
    n = cfg.num_taxels
    cal = TaxelCalibration(taxels=np.arange(n), a=np.full(n, 0.1), b=np.full(n, 1.08), c=np.full(n, 0.16), error_pct=np.zeros(n))
    proc = TactileProcessor(cfg, (1,), calibration=cal)
    f = np.zeros((1, n))
    f[0, 0] = 0.3  # below 0.16 * 2.5 N = 0.4 N
    f[0, 1] = 1.5
    out = proc.condition(f)
    assert out[0, 0] == 0.0
    assert abs(out[0, 1] - 1.5) < 2e-3


def test_capsule_in_a_gap_loads_no_taxel_but_on_a_taxel_does() -> None:
    """A thin rod pressed 0.2 mm deep between two taxels loads none (dead zone); over a taxel it loads that one."""
    cfg = TactileConfig(rows=2, cols=1, pitch=0.001, taxel_radius=0.0003, pad_radius=0.01)
    pos, _ = taxel_layout(cfg)
    across = np.array([0.0, 0.0, 1.0])  # rod axis runs across the pad
    r_rod, depth = 0.0001, 0.0002
    for centre, expected in ((pos.mean(axis=0), 0), (pos[0], 1)):
        n = centre / np.linalg.norm(centre)
        # Rod axis placed so its surface is `depth` below the top of a hemisphere centred at `centre`.
        c = centre + n * (cfg.taxel_radius + r_rod - depth)
        d, _ = capsule_penetration(pos[None], (c - 0.002 * across)[None], (c + 0.002 * across)[None], r_rod, cfg.taxel_radius)
        assert (d[0] > 0).sum() == expected


def _calibration(ids: np.ndarray, c: np.ndarray, source: str = "cal.json") -> TaxelCalibration:
    k = ids.size
    return TaxelCalibration(taxels=np.asarray(ids, np.int64), a=np.full(k, 0.1), b=np.full(k, 1.08), c=np.asarray(c, float),
                            error_pct=np.zeros(k), source=source)


def test_calibration_applies_per_pad_by_taxel_id() -> None:
    """Each pad uses the rows of its own ids (128·p + j): a 1.25 N dead zone on pad 2 silences only pad 2."""
    cfg = TactileConfig()
    n = cfg.num_taxels
    c = np.concatenate([np.full(n, 0.05), np.full(n, 0.2), np.full(n, 0.5)])  # 0.125, 0.5, 1.25 N dead zones
    proc = TactileProcessor(cfg, (2, 3), calibration=_calibration(np.arange(3 * n), c))
    out = proc.condition(np.full((2, 3, n), 1.0))
    assert np.all(out[:, 0] > 0.99) and np.all(out[:, 1] > 0.99)
    np.testing.assert_array_equal(out[:, 2], 0.0)
    # 0.4 N: above pad 0's dead zone, inside pad 1's and pad 2's.
    out = proc.condition(np.full((2, 3, n), 0.4))
    assert np.all(out[:, 0] > 0.39) and np.all(out[:, 1:] == 0.0)


def test_calibration_rows_follow_ids_not_positions() -> None:
    """A file of ids 5..132 calibrates taxels 5..127 of pad 0 and 0..4 of pad 1; the rest pass through quantised."""
    cfg = TactileConfig()
    n = cfg.num_taxels
    ids = np.arange(5, 5 + n)
    c = np.where(ids == 71, 0.5, 0.05)  # only taxel 71 has a 1.25 N dead zone
    proc = TactileProcessor(cfg, (1, 3), calibration=_calibration(ids, c))
    out = proc.condition(np.full((1, 3, n), 1.0))[0]
    assert out[0, 71] == 0.0
    silent = np.argwhere(out == 0.0)
    assert silent.tolist() == [[0, 71]]
    expected_q = np.round(1.0 / cfg.force_resolution) * cfg.force_resolution
    np.testing.assert_array_equal(out[0, :5], expected_q)   # ids 0..4: uncalibrated
    np.testing.assert_array_equal(out[1, 5:], expected_q)   # ids 133..255: uncalibrated
    np.testing.assert_array_equal(out[2], expected_q)
    assert np.all(np.abs(out[1, :5] - 1.0) < 2e-3) and not np.any(out[1, :5] == expected_q)


def test_partial_calibration_of_taxel_71_alone() -> None:
    """A calibration of taxel 71 only (as in the paper) is accepted; the other taxels read as without calibration."""
    cfg = TactileConfig()
    n = cfg.num_taxels
    proc = TactileProcessor(cfg, (1, 3), calibration=_calibration(np.array([71]), np.array([0.16])))
    plain = TactileProcessor(cfg, (1, 3))
    f = np.full((1, 3, n), 0.3)  # below taxel 71's 0.4 N dead zone
    out, ref = proc.condition(f), plain.condition(f)
    assert out[0, 0, 71] == 0.0
    mask = np.ones((1, 3, n), bool)
    mask[0, 0, 71] = False
    np.testing.assert_array_equal(out[mask], ref[mask])


def test_inconsistent_calibration_names_source_and_ids() -> None:
    """Ids beyond the hand's pads, repeated ids and non-positive curve parameters raise InputError naming the file and ids."""
    cfg = TactileConfig()
    n = cfg.num_taxels
    with pytest.raises(InputError, match=r"cal\.json: taxel ids \[384, 390\] address no taxel of 3 pad"):
        TactileProcessor(cfg, (1, 3), calibration=_calibration(np.array([3, 384, 390]), np.zeros(3)))
    with pytest.raises(InputError, match=r"cal\.json: taxel ids repeated: \[7\]"):
        _calibration(np.array([3, 7, 7]), np.zeros(3))
    with pytest.raises(InputError, match=r"cal\.json: 'b' must be finite and > 0; taxel ids \[4\]"):
        TaxelCalibration(taxels=np.array([2, 4]), a=np.ones(2), b=np.array([1.0, 0.0]), c=np.zeros(2), error_pct=np.zeros(2), source="cal.json")
    assert TactileProcessor(cfg, (1, 3), calibration=_calibration(np.array([3 * n - 1]), np.zeros(1))) is not None


def test_nan_reading_of_an_inactive_taxel_leaves_the_pad_finite() -> None:
    """A non-finite reading (a diverged scene) counts as inactive and contributes exact zeros, not NaN·0, to the pad sums."""
    cfg = TactileConfig(force_resolution=0.0)
    pos, nrm = taxel_layout(cfg)
    r = np.zeros(128)
    r[[5, 40]] = [0.3, 0.2]
    r[9] = np.nan
    fr = _frame(TactileProcessor(cfg, (1,)), r, pos, nrm)
    assert fr.active[0].sum() == 2 and not fr.active[0, 9]
    np.testing.assert_allclose(fr.force[0], 0.3 * nrm[5] + 0.2 * nrm[40])
    assert np.isfinite(fr.magnitude).all() and np.isfinite(fr.pressure_centre).all() and np.isfinite(fr.position).all()
