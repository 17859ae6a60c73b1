"""Joint-gain identification by CMA-ES (paper appendix C2, Table C1).

For each joint, find ``(Kp, Kd)`` minimising ``Σ_t (θ_sim,t − θ_real,t)²`` where ``θ_sim`` is
:func:`softact.rigid.writing.joints.simulate_joint` driven by the recorded commanded targets from
the recorded initial angle. Defaults follow Table C1: initial guess ``[25, 1]``, step 0.5,
30 iterations, tolerance 0.05, bounds ``[0.01, 0]``–``[50, 5]``. The step is taken in
coordinates scaled by each parameter's bound range relative to Kd's (pycma's ``CMA_stds``, so
0.5 means 5 N·m/rad on Kp and 0.5 N·m·s/rad on Kd). The tolerance is pycma's ``tolx``, which is
compared in parameter units, not scaled ones: the search stops once every coordinate's step
``σ·sigma_vec_i·sqrt(C_ii)`` (``sigma_vec`` holding the ``CMA_stds`` scaling) and ``σ·sigma_vec·p_c``
are below it, i.e. tol 0.05 means below 0.05 N·m/rad on Kp and 0.05 N·m·s/rad on Kd (0.005 on
Kp in the scaled coordinates of the step).

Input file (``softact writing sysid REAL.npz``): ``t`` ``(T,)`` sample times, s, uniformly
spaced; ``target`` ``(T, J)`` commanded joint angles, rad (held until the next sample);
``measured`` ``(T, J)`` measured joint angles, rad; optional ``joint_names`` ``(J,)`` strings.
"""

from __future__ import annotations

import logging
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from softact.config import require
from softact.errors import InputError
from softact.rigid.writing.joints import simulate_joint

log = logging.getLogger(__name__)

JOINT_NAMES = ("F0_MPP", "F0_DIP", "F1_MPP", "F1_DIP", "F2_MPP", "F2_DIP")
"""Joint order of the writing hand (Table C2)."""


@dataclass(kw_only=True, frozen=True)
class SysIdConfig:
    """CMA-ES settings and the joint model whose gains are fitted."""

    x0: tuple[float, float] = (25.0, 1.0)
    """Initial guess ``(Kp N·m/rad, Kd N·m·s/rad)``."""
    sigma0: float = 0.5
    """Initial CMA-ES step (scaled coordinates, see module docstring)."""
    max_iterations: int = 30
    """CMA-ES iterations per joint."""
    tol: float = 0.05
    """CMA-ES ``tolx``, in parameter units (N·m/rad for Kp, N·m·s/rad for Kd; pycma compares it
    with ``σ·sigma_vec·sqrt(diag C)``, which includes the ``CMA_stds`` scaling; see module docstring)."""
    lower: tuple[float, float] = (0.01, 0.0)
    """Lower bounds ``(Kp, Kd)``."""
    upper: tuple[float, float] = (50.0, 5.0)
    """Upper bounds ``(Kp, Kd)``."""
    joint_inertia: float = 0.01
    """Joint inertia including reflected rotor inertia, kg·m² (must match the environment's)."""
    substeps: int = 5
    """Integration steps per recorded sample."""
    seed: int = 0
    """CMA-ES seed."""

    def __post_init__(self) -> None:
        require(self.sigma0 > 0, "sigma0", f"must be > 0, got {self.sigma0}")
        require(self.max_iterations >= 1, "max_iterations", f"must be >= 1, got {self.max_iterations}")
        require(self.tol > 0, "tol", f"must be > 0, got {self.tol}")
        require(all(lo < hi for lo, hi in zip(self.lower, self.upper)), "lower", f"must be below upper {self.upper}, got {self.lower}")
        require(all(lo <= x <= hi for lo, x, hi in zip(self.lower, self.x0, self.upper)), "x0", f"must lie within the bounds, got {self.x0}")
        require(self.joint_inertia > 0, "joint_inertia", f"must be > 0 kg·m², got {self.joint_inertia}")
        require(self.substeps >= 1, "substeps", f"must be >= 1, got {self.substeps}")


@dataclass(frozen=True)
class JointRecording:
    """Commanded and measured trajectories of ``J`` joints.

    Attributes:
        t: ``(T,)`` s. target: ``(T, J)`` rad. measured: ``(T, J)`` rad. joint_names: ``J`` names.
    """

    t: np.ndarray
    target: np.ndarray
    measured: np.ndarray
    joint_names: tuple[str, ...]

    @property
    def dt(self) -> float:
        """Sample interval, s."""
        return float(self.t[1] - self.t[0])


def load_recording(path: str | os.PathLike[str]) -> JointRecording:
    """Load and validate a recording NPZ (format in the module docstring).

    Raises:
        InputError: Missing file or key, wrong shape, non-finite values, or non-uniform ``t``.
    """
    p = Path(path)
    try:
        data = np.load(p, allow_pickle=False)
    except OSError as exc:
        raise InputError(f"{p}: cannot read joint recording ({exc})") from exc
    except ValueError as exc:
        raise InputError(f"{p}: not a valid .npz file ({exc})") from exc
    with data:
        for key in ("t", "target", "measured"):
            if key not in data.files:
                raise InputError(f"{p}: missing key {key!r}; expected t (T,) s, target (T, J) rad, measured (T, J) rad")
        t = np.asarray(data["t"], float)
        target = np.asarray(data["target"], float)
        measured = np.asarray(data["measured"], float)
        names = tuple(str(n) for n in data["joint_names"]) if "joint_names" in data.files else None
    if t.ndim != 1 or t.size < 3:
        raise InputError(f"{p}: key 't': expected shape (T,) with T >= 3 sample times in s, got {t.shape}")
    if target.ndim == 1:
        target = target[:, None]
    if measured.ndim == 1:
        measured = measured[:, None]
    if target.shape[0] != t.size or target.ndim != 2:
        raise InputError(f"{p}: key 'target': expected shape ({t.size}, J) rad, got {target.shape}")
    if measured.shape != target.shape:
        raise InputError(f"{p}: key 'measured': expected shape {target.shape} (same as target), got {measured.shape}")
    for key, arr in (("t", t), ("target", target), ("measured", measured)):
        if not np.all(np.isfinite(arr)):
            raise InputError(f"{p}: key {key!r}: contains NaN or inf")
    dts = np.diff(t)
    if np.any(dts <= 0) or np.ptp(dts) > 1e-6 * max(abs(dts.mean()), 1e-12) + 1e-9:
        raise InputError(f"{p}: key 't': sample times must be strictly increasing and uniformly spaced")
    j = target.shape[1]
    if names is None:
        names = JOINT_NAMES if j == len(JOINT_NAMES) else tuple(f"joint{i}" for i in range(j))
    elif len(names) != j:
        raise InputError(f"{p}: key 'joint_names': expected {j} names, got {len(names)}")
    return JointRecording(t=t, target=target, measured=measured, joint_names=names)


@dataclass(frozen=True)
class JointFit:
    """Fitted gains of one joint.

    Attributes:
        name: Joint name. kp: N·m/rad. kd: N·m·s/rad.
        rms_error: RMS angle residual, rad. iterations: CMA-ES iterations used.
    """

    name: str
    kp: float
    kd: float
    rms_error: float
    iterations: int


def fit_joint(target: np.ndarray, measured: np.ndarray, dt: float, cfg: SysIdConfig, name: str = "joint") -> JointFit:
    """Fit ``(Kp, Kd)`` of one joint by CMA-ES (population evaluated in one batched simulation).

    Args:
        target: ``(T,)`` commanded angles, rad. measured: ``(T,)`` measured angles, rad.
        dt: Sample interval, s. cfg: Settings. name: For the result.
    """
    import cma

    lo, hi = np.asarray(cfg.lower), np.asarray(cfg.upper)
    stds = (hi - lo) / (hi - lo)[1]

    def loss(pop: np.ndarray) -> np.ndarray:
        pop = np.clip(pop, lo, hi)
        sim = simulate_joint(target, measured[0], pop[:, 0], pop[:, 1], cfg.joint_inertia, dt, cfg.substeps)
        return ((sim - measured[:, None]) ** 2).sum(axis=0)

    es = cma.CMAEvolutionStrategy(
        list(cfg.x0), cfg.sigma0,
        {"bounds": [list(lo), list(hi)], "CMA_stds": list(stds), "maxiter": cfg.max_iterations,
         "tolx": cfg.tol, "seed": cfg.seed + 1, "verbose": -9},
    )
    while not es.stop():
        pop = np.asarray(es.ask())
        es.tell(list(pop), list(loss(pop)))
    best = np.clip(np.asarray(es.result.xbest), lo, hi)
    sse = float(loss(best[None])[0])
    log.info("joint %s: kp=%.3f kd=%.3f after %d iterations", name, best[0], best[1], es.countiter)
    return JointFit(name=name, kp=float(best[0]), kd=float(best[1]), rms_error=float(np.sqrt(sse / target.size)), iterations=int(es.countiter))


def fit_gains(rec: JointRecording, cfg: SysIdConfig) -> list[JointFit]:
    """Fit every joint of a recording independently."""
    return [fit_joint(rec.target[:, j], rec.measured[:, j], rec.dt, cfg, rec.joint_names[j]) for j in range(rec.target.shape[1])]


def excitation_targets(rng: np.random.Generator, num_samples: int, num_joints: int, dt: float, hold: float = 0.25, amplitude: float = 0.5) -> np.ndarray:
    """Random step sequence of commanded angles ``(T, J)`` (rad), a new level every ``hold`` s, for synthetic recordings."""
    per = max(1, int(round(hold / dt)))
    levels = rng.uniform(-amplitude, amplitude, size=(num_samples // per + 1, num_joints))
    return np.repeat(levels, per, axis=0)[:num_samples]
