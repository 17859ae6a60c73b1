"""Low-level finger controller (SoftAct appendix G): actuation → fingertip displacement data and an inverse model.

1. :func:`record_dataset` settles one simulated finger under random held actuations (uniform
   within the torque limits, one actuation per world, batched) and records the fingertip
   displacement from the relaxed finger, in the finger's local frame (x = inward flexion axis,
   y = radial, z = finger axis).
2. :func:`fit_inverse_model` trains a forward MLP ``f: τ → d`` on the data and then an inverse
   MLP ``g: d → τ`` through the frozen forward model (distal supervised learning, Jordan &
   Rumelhart 1992): loss ``|f(g(d)) − d|² + (w / A) |g(d) / τ_max|²`` (``A`` torques, so ``w``
   weighs the mean squared normalised torque). Plain regression of τ on d
   would average the many actuations that reach one point (14 torques → 3 coordinates); the
   distal loss picks one smooth, small-torque solution instead. ``g``'s output is squashed into
   the torque limits.
3. The held-out error is ``|f(g(d)) − d|`` on unseen displacements (surrogate) and, with
   :func:`verify_in_sim`, the error of the simulated fingertip under ``g(d)``.
"""

from __future__ import annotations

import dataclasses
import logging
import os
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from softact.config import require
from softact.errors import InputError
from softact.fileio import atomic_path, save_npz_atomic, write_json_atomic
from softact.sim.config import HandSimConfig

if TYPE_CHECKING:
    from softact.sim.hand_model import SimSoftHand

log = logging.getLogger(__name__)


@dataclass(kw_only=True, frozen=True)
class ControllerConfig:
    """Data and training settings of the low-level inverse model."""

    samples: int = 4096
    """Random actuations to record."""
    batch_worlds: int = 1024
    """Worlds simulated at once while recording."""
    settle_time: float = 0.6
    """Longest settling time per batch, s."""
    settle_tol: float = 2.0e-6
    """Fingertip motion over 20 ms below which a batch has settled, m."""
    test_fraction: float = 0.15
    """Held-out share of the data."""
    hidden: int = 128
    """Width of the two hidden layers of both MLPs."""
    epochs: int = 400
    """Full-batch Adam epochs of each MLP."""
    lr: float = 3.0e-3
    """Adam learning rate."""
    torque_weight: float = 1.0e-3
    """Weight of the mean (over the A torques) squared normalised torque in the inverse model's loss."""
    seed: int = 0
    """Seed of sampling, the split and initialisation."""

    def __post_init__(self) -> None:
        require(self.samples >= 10, "samples", f"must be >= 10, got {self.samples}")
        require(self.batch_worlds >= 1, "batch_worlds", f"must be >= 1, got {self.batch_worlds}")
        require(0.0 < self.test_fraction < 0.9, "test_fraction", f"must be in (0, 0.9), got {self.test_fraction}")
        for name in ("settle_time", "settle_tol", "lr", "hidden", "epochs"):
            require(getattr(self, name) > 0, name, f"must be > 0, got {getattr(self, name)}")
        require(self.torque_weight >= 0, "torque_weight", f"must be >= 0, got {self.torque_weight}")


def single_finger_config(cfg: HandSimConfig) -> HandSimConfig:
    """The one-finger, object-free, ground-free version of ``cfg`` used for controller data."""
    return dataclasses.replace(cfg, num_fingers=1, objects=(), ground=False)


def _settled_tips(hand_cfg: HandSimConfig, tau: np.ndarray, ctrl: ControllerConfig,
                  device: str | None) -> tuple[np.ndarray, SimSoftHand]:
    from softact.sim.hand_model import SimSoftHand

    hand = SimSoftHand(hand_cfg, device=device, max_worlds=ctrl.batch_worlds, settle_time=ctrl.settle_time,
                       settle_tol=ctrl.settle_tol)
    rest = hand.fingertip_positions(hand.rest_actuation())
    tips = hand.fingertip_positions(tau)
    return tips - rest, hand


def record_dataset(hand_cfg: HandSimConfig, ctrl: ControllerConfig, device: str | None = None) -> dict[str, np.ndarray]:
    """Random actuations of one finger and the settled fingertip displacements.

    Returns:
        ``actuation (n, A)`` N·m; ``displacement (n, 3)`` m in the finger frame (x inward-flexion
        axis, y radial, z finger axis); ``settle_time (batches,)`` s.
    """
    cfg = single_finger_config(hand_cfg)
    rng = np.random.default_rng(ctrl.seed)
    lim = cfg.finger.torque_limit
    tau = rng.uniform(-lim, lim, size=(ctrl.samples, 1, cfg.actuation_dim))
    disp, hand = _settled_tips(cfg, tau, ctrl, device)
    frame = hand.finger_frames[0]
    local = disp[:, 0] @ frame  # EE → finger frame
    return {"actuation": tau[:, 0], "displacement": local, "settle_time": np.array(hand.last_settle_times)}


def _mlp(n_in: int, n_out: int, hidden: int):
    import torch

    return torch.nn.Sequential(
        torch.nn.Linear(n_in, hidden), torch.nn.SiLU(), torch.nn.Linear(hidden, hidden), torch.nn.SiLU(),
        torch.nn.Linear(hidden, n_out),
    )


@dataclass
class InverseModel:
    """Trained forward and inverse MLPs with their normalisation (SI units in and out).

    Attributes:
        forward: ``τ / τ_max → d / d_scale``.
        inverse: ``d / d_scale → atanh-free pre-activation``; actuation = τ_max · tanh(output).
        torque_limit: τ_max, N·m.
        disp_scale: Displacement scale, m.
        metrics: Train/held-out errors, mm.
    """

    forward: object
    inverse: object
    torque_limit: float
    disp_scale: float
    metrics: dict

    def actuation(self, displacement: np.ndarray) -> np.ndarray:
        """Actuation ``(n, A)`` N·m for desired displacements ``(n, 3)`` m (finger frame)."""
        import torch

        with torch.no_grad():
            d = torch.as_tensor(np.asarray(displacement) / self.disp_scale, dtype=torch.float32)
            return (self.torque_limit * torch.tanh(self.inverse(d))).numpy().astype(float)

    def predict_displacement(self, actuation: np.ndarray) -> np.ndarray:
        """Surrogate forward model: displacement ``(n, 3)`` m for actuation ``(n, A)`` N·m."""
        import torch

        with torch.no_grad():
            t = torch.as_tensor(np.asarray(actuation) / self.torque_limit, dtype=torch.float32)
            return self.forward(t).numpy().astype(float) * self.disp_scale


def split_indices(n: int, test_fraction: float, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Seeded random train/test split of ``range(n)``."""
    perm = np.random.default_rng(seed + 1).permutation(n)
    n_test = max(1, int(round(test_fraction * n)))
    return perm[n_test:], perm[:n_test]


def fit_inverse_model(actuation: np.ndarray, displacement: np.ndarray, torque_limit: float,
                      ctrl: ControllerConfig) -> InverseModel:
    """Train the forward then the inverse MLP; held-out errors in ``metrics`` (mm)."""
    import torch

    torch.manual_seed(ctrl.seed)
    tau = np.asarray(actuation, dtype=float)
    disp = np.asarray(displacement, dtype=float)
    if tau.ndim != 2 or disp.shape != (len(tau), 3):
        raise ValueError(f"actuation (n, A) and displacement (n, 3) expected, got {tau.shape} and {disp.shape}")
    scale = float(np.abs(disp).max()) or 1.0
    train, test = split_indices(len(tau), ctrl.test_fraction, ctrl.seed)
    t_all = torch.as_tensor(tau / torque_limit, dtype=torch.float32)
    d_all = torch.as_tensor(disp / scale, dtype=torch.float32)
    fwd = _mlp(tau.shape[1], 3, ctrl.hidden)
    opt = torch.optim.Adam(fwd.parameters(), lr=ctrl.lr)
    for _ in range(ctrl.epochs):
        opt.zero_grad()
        loss = torch.mean((fwd(t_all[train]) - d_all[train]) ** 2)
        loss.backward()
        opt.step()
    for p in fwd.parameters():
        p.requires_grad_(False)
    inv = _mlp(3, tau.shape[1], ctrl.hidden)
    opt = torch.optim.Adam(inv.parameters(), lr=ctrl.lr)
    for _ in range(ctrl.epochs):
        opt.zero_grad()
        u = torch.tanh(inv(d_all[train]))
        loss = torch.mean(torch.sum((fwd(u) - d_all[train]) ** 2, dim=1)) + ctrl.torque_weight * torch.mean(
            torch.sum(u**2, dim=1)) * (1.0 / tau.shape[1])
        loss.backward()
        opt.step()
    model = InverseModel(fwd, inv, torque_limit, scale, {})

    def err_mm(idx: np.ndarray) -> np.ndarray:
        return 1e3 * np.linalg.norm(model.predict_displacement(model.actuation(disp[idx])) - disp[idx], axis=1)

    fwd_err = 1e3 * np.linalg.norm(model.predict_displacement(tau[test]) - disp[test], axis=1)
    model.metrics = {
        "forward_heldout_mm_mean": float(fwd_err.mean()),
        "inverse_surrogate_train_mm_mean": float(err_mm(train).mean()),
        "inverse_surrogate_heldout_mm_mean": float(err_mm(test).mean()),
        "inverse_surrogate_heldout_mm_p95": float(np.percentile(err_mm(test), 95)),
        "displacement_range_mm": float(1e3 * np.linalg.norm(disp, axis=1).max()),
        "n_train": int(len(train)),
        "n_test": int(len(test)),
    }
    log.info("inverse model: held-out surrogate error %.2f mm (forward %.2f mm)",
             model.metrics["inverse_surrogate_heldout_mm_mean"], model.metrics["forward_heldout_mm_mean"])
    return model


def verify_in_sim(model: InverseModel, targets: np.ndarray, hand_cfg: HandSimConfig, ctrl: ControllerConfig,
                  device: str | None = None) -> np.ndarray:
    """Simulated fingertip error ``(n,)`` in mm when the finger is driven by ``model.actuation(targets)``."""
    cfg = single_finger_config(hand_cfg)
    tau = model.actuation(targets)[:, None, :]
    disp, hand = _settled_tips(cfg, tau, ctrl, device)
    local = disp[:, 0] @ hand.finger_frames[0]
    return 1e3 * np.linalg.norm(local - targets, axis=1)


def plot_dataset(displacement: np.ndarray, path: str, max_points: int = 2000, seed: int = 0) -> None:
    """Down-sampled 3-D scatter of fingertip displacements (mm), like the appendix's Fig. 8, to a PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from softact.fileio import atomic_path

    d = np.asarray(displacement) * 1e3
    idx = np.random.default_rng(seed).permutation(len(d))[:max_points]
    fig = plt.figure(figsize=(6, 5))
    ax = fig.add_subplot(projection="3d")
    sc = ax.scatter(d[idx, 0], d[idx, 1], d[idx, 2], c=d[idx, 2], s=4, cmap="viridis")
    ax.set_xlabel("x (inward flexion axis) [mm]")
    ax.set_ylabel("y (radial) [mm]")
    ax.set_zlabel("z (finger axis) [mm]")
    ax.set_title(f"Fingertip displacement, {len(idx)} of {len(d)} samples")
    fig.colorbar(sc, ax=ax, shrink=0.6, pad=0.15, label="z [mm]")
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=120, format="png")
    plt.close(fig)


def load_dataset(path: str | os.PathLike[str], actuation_dim: int) -> dict[str, np.ndarray]:
    """A recorded ``dataset.npz``: ``actuation (n, A)`` N·m and ``displacement (n, 3)`` m.

    Raises:
        InputError: An unreadable file or a missing or wrongly shaped key, naming the file and key.
    """
    try:
        with np.load(path) as npz:
            data = {k: np.asarray(npz[k]) for k in npz.files}
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as exc:
        raise InputError(f"{path}: cannot read dataset ({exc})") from exc
    for key, width, unit in (("actuation", actuation_dim, "N·m"), ("displacement", 3, "m")):
        if key not in data or data[key].ndim != 2 or data[key].shape[1] != width:
            got = "missing" if key not in data else f"shape {data[key].shape}"
            raise InputError(f"{path}: key '{key}' must be an (n, {width}) array ({unit}), got {got}")
    if len(data["actuation"]) != len(data["displacement"]):
        raise InputError(f"{path}: 'actuation' and 'displacement' must have the same number of rows, got "
                         f"{len(data['actuation'])} and {len(data['displacement'])}")
    return data


def save_inverse_model(path: str | os.PathLike[str], model: InverseModel, ctrl: ControllerConfig, actuation_dim: int) -> None:
    """Write both MLPs and their scaling as a torch file (atomically)."""
    import torch

    with atomic_path(path) as tmp:
        torch.save({"forward": model.forward.state_dict(), "inverse": model.inverse.state_dict(),
                    "torque_limit": model.torque_limit, "disp_scale": model.disp_scale,
                    "hidden": ctrl.hidden, "actuation_dim": actuation_dim}, tmp)


def run_controller(hand_cfg: HandSimConfig, ctrl: ControllerConfig, out: str | os.PathLike[str], *,
                   dataset: str | os.PathLike[str] | None = None, verify: int = 0, plot: bool = True,
                   device: str | None = None) -> dict[str, float]:
    """Body of ``softact sim-controller``: record (or load) the data, fit the inverse model, write the outputs.

    Writes ``config.json`` first, then ``dataset.npz`` (when recorded), ``dataset.png`` (``plot``),
    ``inverse_model.pt`` and ``metrics.json`` to ``out``, each atomically.

    Args:
        hand_cfg: The simulated hand (its first finger is used, :func:`single_finger_config`).
        ctrl: Data, model and training settings.
        out: Output folder (created).
        dataset: A recorded ``dataset.npz`` to reuse instead of recording.
        verify: Held-out targets to re-simulate under the inverse model (0: none).
        plot: Write the displacement-cloud PNG.
        device: Warp device (None: Warp's default).

    Returns:
        The metrics (held-out errors in mm).
    """
    from softact.config import config_to_dict
    from softact.sim.warp_setup import init_warp

    if verify < 0:
        raise InputError(f"verify: expected >= 0 held-out targets, got {verify}")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    write_json_atomic(out / "config.json", {"hand": config_to_dict(hand_cfg), "controller": config_to_dict(ctrl),
                                            "dataset": None if dataset is None else str(dataset), "verify": verify,
                                            "device": device})
    if dataset is not None:
        data = load_dataset(dataset, hand_cfg.actuation_dim)
    else:
        init_warp()
        data = record_dataset(hand_cfg, ctrl, device=device)
        save_npz_atomic(out / "dataset.npz", data)
        log.info("recorded %d samples", len(data["actuation"]))
    if plot:
        plot_dataset(data["displacement"], str(out / "dataset.png"), seed=ctrl.seed)
    model = fit_inverse_model(data["actuation"], data["displacement"], hand_cfg.finger.torque_limit, ctrl)
    metrics = dict(model.metrics)
    if verify > 0:
        init_warp()
        _, test = split_indices(len(data["actuation"]), ctrl.test_fraction, ctrl.seed)
        err = verify_in_sim(model, data["displacement"][test[:verify]], hand_cfg, ctrl, device=device)
        metrics.update({"inverse_sim_heldout_mm_mean": float(err.mean()),
                        "inverse_sim_heldout_mm_p95": float(np.percentile(err, 95)), "n_verify": int(len(err))})
    save_inverse_model(out / "inverse_model.pt", model, ctrl, hand_cfg.actuation_dim)
    write_json_atomic(out / "metrics.json", metrics)
    return metrics
