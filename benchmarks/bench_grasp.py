"""Timing of the grasp-adaptation pieces on the CPU (median of repeats, one process).

Rows: ReliableGMR.predict per query (plain GMR and with projection) against the ``gmr`` package's
``GMM.condition`` + mean on the same model (baseline); the force-closure LP against Ferrari–Canny
(qhull); one control period (10 ms of physics) of the NumPy stand-in (baseline) and of the Newton
backend (Steel with and without Warp graph capture, at two substeps, and CPU MuJoCo), and one
recorded second of a model-run trial on the default Newton backend.

Run: ``python benchmarks/bench_grasp.py [--repeats 7]``.
"""

from __future__ import annotations

import argparse
import platform
import time

import numpy as np


def _median_time(fn, repeats: int, number: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(number):
            fn()
        times.append((time.perf_counter() - t0) / number)
    return float(np.median(times))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--repeats", type=int, default=7)
    args = parser.parse_args()
    from gmr import GMM

    from softact.rigid.grasp.episode import ModelPolicy, NoTeacher
    from softact.rigid.grasp.force_closure import ferrari_canny, force_closure_lp
    from softact.rigid.grasp.learning import GraspLab, LearningConfig
    from softact.rigid.grasp.newton_sim import NewtonGraspSim, NewtonSimConfig
    from softact.rigid.grasp.objects import get_object
    from softact.rigid.grasp.sim import PenaltyGraspSim
    from softact.sim.warp_setup import init_warp

    init_warp()
    rng = np.random.default_rng(0)
    cfg = LearningConfig(demo_duration=3.0)
    lab = GraspLab(get_object("small_can"), cfg, seed=0)
    demo = lab.demonstrate()
    model = lab.fit(demo)
    phi = demo.phi[len(demo.phi) // 2]
    far = phi + 0.3 * rng.normal(size=9)
    alpha = np.ones(3)
    ref = GMM(n_components=model.n_components_, priors=model.weights_, means=model.means_, covariances=model.covariances_)
    idx = np.arange(10, 19)

    def gmr_ref() -> None:
        c = ref.condition(idx, phi)
        (c.priors[:, None] * c.means).sum(axis=0)

    rows = []
    t_ref = _median_time(gmr_ref, args.repeats, 200)
    rows.append(("gmr.GMM.condition + mean (baseline)", t_ref, 1.0))
    t = _median_time(lambda: model.predict(phi, alpha, project=False), args.repeats, 200)
    rows.append(("ReliableGMR.predict (no projection)", t, t / t_ref))
    t = _median_time(lambda: model.predict(far, alpha), args.repeats, 50)
    rows.append(("ReliableGMR.predict (far query, projected)", t, t / t_ref))
    ang = 2 * np.pi * np.arange(3) / 3
    pts = 0.03 * np.stack([np.cos(ang), np.sin(ang), np.zeros(3)], 1)
    nrm = -pts / 0.03
    t_lp = _median_time(lambda: force_closure_lp(pts, nrm, 0.5, num_edges=6), args.repeats, 50)
    rows.append(("force_closure_lp, 3 contacts x 6 edges (baseline)", t_lp, 1.0))
    t = _median_time(lambda: ferrari_canny(pts, nrm, 0.5, num_edges=6), args.repeats, 50)
    rows.append(("ferrari_canny (qhull), same grasp", t, t / t_lp))
    sim = PenaltyGraspSim(cfg.sim, lab.hand)
    sim.reset(lab.obj, lab.theta_squeeze, lab.x0, rng)
    t_step = _median_time(lambda: sim.step(np.zeros(7)), args.repeats, 50)
    rows.append((f"PenaltyGraspSim.step ({sim.config.control_dt * 1e3:.0f} ms of physics, baseline)", t_step, 1.0))
    for label, ncfg in (
        ("Steel + pads, dt 5 ms, no graph capture", NewtonSimConfig(graph_capture=False)),
        ("Steel + pads, dt 5 ms, Warp CPU graph (default)", NewtonSimConfig()),
        ("Steel + pads, dt 2 ms, Warp CPU graph", NewtonSimConfig(dt=0.002)),
        ("MuJoCo CPU, elliptic, impratio 100, dt 2 ms", NewtonSimConfig(solver="mujoco", dt=0.002, compliant_pads=False)),
    ):
        nsim = NewtonGraspSim(cfg.sim, lab.hand, ncfg)
        nsim.reset(lab.obj, lab.theta_squeeze, lab.x0, rng)
        nsim.step(np.zeros(7))  # graph capture / warm-up
        t = _median_time(lambda s=nsim: s.step(np.zeros(7)), args.repeats, 20)
        rows.append((f"NewtonGraspSim.step, {label}", t, t / t_step))
    model_run = (lambda: lab._run(ModelPolicy(model, sigma_floor=np.deg2rad(5.0)), NoTeacher(), 1.0, pre_grasp=False))
    t_trial = _median_time(model_run, max(3, args.repeats // 2), 1)
    rows.append(("model-run trial on Newton (default), per simulated second", t_trial, t_trial / (t_step * 100)))
    print(f"device: CPU ({platform.processor() or platform.machine()}), numpy {np.__version__}")
    print(f"{'case':<58s} {'median':>12s} {'ratio':>8s}")
    for name, sec, ratio in rows:
        unit = f"{sec * 1e3:9.3f} ms" if sec >= 1e-3 else f"{sec * 1e6:9.1f} us"
        print(f"{name:<58s} {unit:>12s} {ratio:8.2f}")


if __name__ == "__main__":
    main()
