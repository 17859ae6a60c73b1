"""Low-level controller learning: inverse model through a forward model, on analytic spine data."""

from __future__ import annotations

import numpy as np
import torch

from softact.hands.spine import QuasiStaticSpineHand, SpineHandConfig
from softact.sim.controller import ControllerConfig, fit_inverse_model, plot_dataset, split_indices


def test_inverse_model_reaches_held_out_targets(rng, tmp_path) -> None:
    """Trained on quasi-static spine data, the inverse model's actuations reach held-out targets (checked analytically)."""
    hand = QuasiStaticSpineHand(SpineHandConfig(num_fingers=1))
    lim = 0.02
    tau = rng.uniform(-lim, lim, size=(1200, 14))
    rest = hand.fingertip_positions(hand.rest_actuation())[0]
    disp = hand.fingertip_positions(tau[:, None, :])[:, 0] - rest
    ctrl = ControllerConfig(samples=1200, epochs=300, hidden=64, seed=0)
    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # tiny MLPs: extra threads only contend on a shared CPU
    try:
        model = fit_inverse_model(tau, disp, lim, ctrl)
    finally:
        torch.set_num_threads(threads)
    _, test = split_indices(len(tau), ctrl.test_fraction, ctrl.seed)
    tau_hat = model.actuation(disp[test])
    assert np.all(np.abs(tau_hat) <= lim + 1e-9)
    reached = hand.fingertip_positions(tau_hat[:, None, :])[:, 0] - rest
    err_mm = 1e3 * np.linalg.norm(reached - disp[test], axis=1)
    range_mm = 1e3 * np.linalg.norm(disp, axis=1).max()
    assert np.mean(err_mm) < 0.1 * range_mm
    assert model.metrics["n_test"] == len(test)
    plot_dataset(disp, str(tmp_path / "scatter.png"), max_points=300)
    assert (tmp_path / "scatter.png").stat().st_size > 1000


def _spine_dataset(rng: np.random.Generator, n: int) -> dict[str, np.ndarray]:
    hand = QuasiStaticSpineHand(SpineHandConfig(num_fingers=1))
    tau = rng.uniform(-0.02, 0.02, size=(n, 14))
    rest = hand.fingertip_positions(hand.rest_actuation())[0]
    return {"actuation": tau, "displacement": hand.fingertip_positions(tau[:, None, :])[:, 0] - rest}


def test_sim_controller_cli_on_a_recorded_dataset(rng, tmp_path, capsys) -> None:
    """``softact sim-controller --dataset`` fits from a file and writes config, model and metrics with the printed numbers."""
    import json

    from softact.cli import main

    data = _spine_dataset(rng, 300)
    np.savez(tmp_path / "data.npz", **data)
    out = tmp_path / "out"
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        code = main(["sim-controller", "--dataset", str(tmp_path / "data.npz"), "--out", str(out), "--no-plot",
                     "--set", "epochs=20", "--set", "hidden=16"])
    finally:
        torch.set_num_threads(threads)
    assert code == 0
    printed = json.loads(capsys.readouterr().out)
    assert json.loads((out / "metrics.json").read_text()) == printed
    assert printed["n_test"] == len(split_indices(300, ControllerConfig().test_fraction, 0)[1])
    saved = torch.load(out / "inverse_model.pt")
    assert saved["actuation_dim"] == 14 and saved["hidden"] == 16
    assert json.loads((out / "config.json").read_text())["controller"]["epochs"] == 20
    assert not (out / "dataset.npz").exists()  # reused, not recorded


def test_load_dataset_names_file_and_key(rng, tmp_path) -> None:
    """A corrupt file, a missing key, a wrong width and mismatched rows each raise InputError naming the file."""
    import pytest

    from softact.errors import InputError
    from softact.sim.controller import load_dataset

    bad = tmp_path / "corrupt.npz"
    bad.write_bytes(b"not a zip file")
    with pytest.raises(InputError, match="corrupt.npz: cannot read dataset"):
        load_dataset(bad, 14)
    data = _spine_dataset(rng, 10)
    np.savez(tmp_path / "nokey.npz", actuation=data["actuation"])
    with pytest.raises(InputError, match=r"nokey.npz: key 'displacement' must be an \(n, 3\) array \(m\), got missing"):
        load_dataset(tmp_path / "nokey.npz", 14)
    np.savez(tmp_path / "wide.npz", **data)
    with pytest.raises(InputError, match=r"key 'actuation' must be an \(n, 12\)"):
        load_dataset(tmp_path / "wide.npz", 12)
    np.savez(tmp_path / "rows.npz", actuation=data["actuation"], displacement=data["displacement"][:5])
    with pytest.raises(InputError, match="same number of rows"):
        load_dataset(tmp_path / "rows.npz", 14)
