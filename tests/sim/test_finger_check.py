"""Finger checks (torque bend vs quasi-static spine, own-weight sag) and ``softact validate-sim finger``."""

from __future__ import annotations

import json

import numpy as np
import pytest

pytest.importorskip("newton")

from softact.cli import main  # noqa: E402
from softact.sim.config import FingerConfig, SolverConfig  # noqa: E402
from softact.sim.finger_check import check_finger  # noqa: E402

# A bare 4-capsule spine with heavy capsules: its sag under gravity is a few mm and analytic.
_SPINE = {"soft_body": False, "num_capsules": 4, "length": 0.05, "capsule_density": 20000.0}


def _analytic_sag(fc: FingerConfig, g: float = 9.81) -> float:
    """Small-angle tip drop of a horizontal capsule chain: joint j turns by (distal weight moment) / k."""
    r, seg = fc.capsule_radius, fc.capsule_length
    mass = fc.capsule_density * (np.pi * r**2 * (seg - 2 * r) + 4.0 / 3.0 * np.pi * r**3)
    tip = fc.num_capsules * seg + fc.tip_offset
    sag = 0.0
    for j in range(1, fc.num_capsules):  # joint j at z = j·seg carries capsules j..N-1
        moment = sum(mass * g * ((i + 0.5) * seg - j * seg) for i in range(j, fc.num_capsules))
        sag += moment / fc.joint_stiffness * (tip - j * seg)
    return sag


def test_bare_spine_bend_and_sag_match_analytic() -> None:
    """Without the soft body the bend equals the quasi-static spine's and the sag the small-angle chain's."""
    fc = FingerConfig(**_SPINE)
    # Gravity on the light chain is iteration-limited at few substeps (1 x 10: 2.1x the analytic
    # sag, 2 x 10: 1.11x, 5 x 10: 1.006x, 10 x 20: 1.002x), so this check uses the default 5 x 10.
    r = check_finger(fc, SolverConfig(substeps=5), device="cpu")
    assert r.num_nodes == 0 and r.soft_mass == 0.0
    assert r.bend_ratio == pytest.approx(1.0, abs=0.01)
    assert r.sag == pytest.approx(_analytic_sag(fc), rel=0.02)
    assert r.sag > 3e-4


def test_validate_sim_finger_cli_json(tmp_path, capsys) -> None:
    """The command sweeps substeps from a config file and prints one JSON record per setting."""
    cfg = tmp_path / "spine.yaml"
    cfg.write_text("finger:\n" + "".join(f"  {k}: {str(v).lower()}\n" for k, v in _SPINE.items()))
    code = main(["validate-sim", "finger", "--config", str(cfg), "--substeps", "1", "2", "--device", "cpu", "--json"])
    assert code == 0
    out = json.loads(capsys.readouterr().out)
    assert [o["substeps"] for o in out] == [1, 2]
    assert all(o["bend_ratio"] == pytest.approx(1.0, abs=0.01) for o in out)


def test_bend_torque_above_the_limit_raises_the_limit(capsys) -> None:
    """A bend torque above finger.torque_limit bends the simulated spine by it too (ratio 1, not clipped); zero/NaN are input errors."""
    fc = FingerConfig(**_SPINE, torque_limit=0.02)
    r = check_finger(fc, SolverConfig(substeps=2), bend_torque=0.04, device="cpu", settle_time=0.5)
    assert r.bend_ratio == pytest.approx(1.0, abs=0.01)
    from softact.errors import InputError

    with pytest.raises(InputError, match="bend_torque"):
        check_finger(fc, bend_torque=float("nan"), device="cpu")
    assert main(["validate-sim", "finger", "--bend-torque", "nan", "--device", "cpu"]) == 2
    assert "--bend-torque: expected a non-zero finite torque" in capsys.readouterr().err
