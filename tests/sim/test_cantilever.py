"""Cantilever under gravity vs Euler–Bernoulli, and the ``softact validate-sim cantilever`` command."""

from __future__ import annotations

import json

import pytest

pytest.importorskip("newton")

from softact.cli import main  # noqa: E402
from softact.sim.cantilever import euler_bernoulli_tip, simulate_cantilever  # noqa: E402
from softact.sim.config import MaterialConfig, SolverConfig  # noqa: E402


def test_euler_bernoulli_formula() -> None:
    """qL⁴/(8EI) for the 60×10×10 mm beam of Table IV material is 15.0 mm."""
    assert euler_bernoulli_tip(0.06, 0.01, 0.01, MaterialConfig()) == pytest.approx(0.015016, rel=1e-3)


def test_deflection_grows_toward_beam_theory_with_refinement() -> None:
    """Locking linear tets: the tip deflection is below Euler–Bernoulli and grows as cells shrink."""
    coarse = simulate_cantilever(0.06, 0.01, 0.01, 0.01, device="cpu")
    fine = simulate_cantilever(0.06, 0.01, 0.01, 0.005, device="cpu")
    assert coarse.settled and fine.settled
    assert fine.mass == pytest.approx(6.0e-3, rel=1e-6)
    assert 0.15 < coarse.ratio < fine.ratio < 0.7
    # The probe's converged value at 5 mm cells was 8.45 mm (VBD and corrected SemiImplicit agreed).
    assert fine.tip_deflection == pytest.approx(8.4e-3, rel=0.05)


@pytest.mark.slow
def test_fine_mesh_converges_with_more_iterations() -> None:
    """At 2.5 mm cells the default 5×10 VBD settings are iteration-limited; 10×20 reaches ~0.79 of EB."""
    r = simulate_cantilever(0.06, 0.01, 0.01, 0.0025, solver=SolverConfig(substeps=10, iterations=20), device="cpu")
    assert 0.72 < r.ratio < 0.86


def test_validate_sim_cli_json(capsys) -> None:
    """The command prints JSON with the simulated deflection, the beam value and their ratio."""
    code = main(["validate-sim", "cantilever", "--length", "0.04", "--width", "0.01", "--height", "0.01",
                 "--cell", "0.01", "--device", "cpu", "--json"])
    assert code == 0
    out = json.loads(capsys.readouterr().out)
    assert out["ratio"] == pytest.approx(out["tip_deflection"] / out["euler_bernoulli"])
    assert out["cells"] == [4, 1, 1] and out["tip_deflection"] > 0


def test_validate_sim_rejects_bad_size(capsys) -> None:
    """A non-positive size is a clean input error (exit code 2) naming the option and units."""
    assert main(["validate-sim", "cantilever", "--length", "-1", "--device", "cpu"]) == 2
    assert "--length" in capsys.readouterr().err
