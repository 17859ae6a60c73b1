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
