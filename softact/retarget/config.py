"""Configuration of the two-stage retargeter (values in ``configs/retarget.yaml``)."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Literal

from softact.config import require
from softact.hands.spine import SpineHandConfig

MAX_FINGERTIP_LENGTH = 0.5
"""Upper bound on the fingertip-scale lengths of the config (``stage1.overlap_radius``,
``stage2.delta_max``, ``stage2.max_step``, ``stage2.tolerance``), m: more than half a metre is
larger than any hand, so such a value was almost surely given in mm."""


def _length(value: float, field: str, default: float) -> None:
    require(value <= MAX_FINGERTIP_LENGTH, field,
            f"must be <= {MAX_FINGERTIP_LENGTH} m (a fingertip-scale length in metres, default {default}; mm given?), got {value}")


@dataclass(kw_only=True, frozen=True)
class Stage1Config:
    """Offline force-balanced finger assignment (paper Appendix C)."""

    heat_decay: float = 100.0
    """λ of the heat kernel exp(−λ d_geo) that diffuses contact forces over the hand, 1/m."""
    heat_cutoff: float = 1e-4
    """Kernel values below this are dropped (bounds the Dijkstra search radius to −ln(cutoff)/λ)."""
    allocation: Literal["force", "uniform"] = "force"
    """``force``: min-max allocation on the per-finger loads; ``uniform``: every finger load 1
    (the ablation without force-balanced allocation)."""
    geodesic_frame: int = 0
    """Frame whose hand surface defines geodesic distances (articulation is near-isometric)."""
    workspace_samples: int = 2000
    """Random actuations per robot finger used to estimate its workspace W_i."""
    overlap_radius: float = 0.006
    """A human envelope point lies in W_i when a workspace sample is within this distance, m."""
    overlap_min_fraction: float = 0.05
    """W_i ∩ W_r ≠ ∅ when at least this fraction of finger r's aligned envelope lies in W_i."""
    mismatch_penalty: float = 1.0
    """β: matching cost added when the workspaces do not overlap, m."""
    alignment_scale: bool = True
    """Estimate a scale in the Procrustes alignment (else rigid)."""
    alignment_angles: int = 24
    """In-plane rotations tried to initialise the alignment–matching iteration."""
    alignment_iterations: int = 10
    """Maximum Procrustes ↔ Hungarian refinement rounds."""

    def __post_init__(self) -> None:
        require(self.heat_decay > 0, "heat_decay", f"must be > 0 1/m, got {self.heat_decay}")
        require(0 < self.heat_cutoff < 1, "heat_cutoff", f"must be in (0, 1), got {self.heat_cutoff}")
        require(self.allocation in ("force", "uniform"), "allocation", f"must be 'force' or 'uniform', got {self.allocation!r}")
        require(self.geodesic_frame >= 0, "geodesic_frame", f"must be >= 0, got {self.geodesic_frame}")
        require(self.workspace_samples >= 10, "workspace_samples", f"must be >= 10, got {self.workspace_samples}")
        require(self.overlap_radius > 0, "overlap_radius", f"must be > 0 m, got {self.overlap_radius}")
        _length(self.overlap_radius, "overlap_radius", 0.006)
        require(0 < self.overlap_min_fraction <= 1, "overlap_min_fraction", f"must be in (0, 1], got {self.overlap_min_fraction}")
        require(self.mismatch_penalty >= 0, "mismatch_penalty", f"must be >= 0 m, got {self.mismatch_penalty}")
        require(self.alignment_angles >= 1, "alignment_angles", f"must be >= 1, got {self.alignment_angles}")
        require(self.alignment_iterations >= 1, "alignment_iterations", f"must be >= 1, got {self.alignment_iterations}")


@dataclass(kw_only=True, frozen=True)
class Stage2Config:
    """Online contact-informed fingertip refinement and tracking (paper Appendix D)."""

    refine: bool = True
    """Apply the contact pull δ (False: the ablation without Stage 2 refinement)."""
    contact_decay: float = 50.0
    """λ of the contact weights w_ij = ‖f_j‖ exp(−λ d_geo(s_i, c_j)), 1/m (d_geo on the human hand
    surface from the fingertip of the human finger π(i) that robot finger i tracks)."""
    delta_max: float = 0.015
    """Bound on the fingertip adjustment ‖δ_i‖ in the robot EE frame, m. δ_i pulls robot finger
    i's mapped target toward the demonstrated contacts, both in world coordinates (unscaled)."""
    epsilon: float = 0.05
    """ε in the denominator Σ_j w_ij + ε, N: the contact weight at which the pull is half the way to the
    weighted contact centre, since δ_i = Σw/(Σw + ε) · (weighted centre − s_i). With λ = 50/m a 1 N contact
    pulls at half strength ln(1/0.05)/λ = 6 cm away on the hand (geodesic); a 1 N contact on another finger,
    10–15 cm away through the palm, pulls by 1–12 % of the way, so a finger without contacts of its own stays
    (nearly) on its reference. A vanishing ε (1e-9, the value before 2026-12-22) makes δ the full weighted mean
    whatever the distance: λ then only mixes the contacts, and every finger is pulled δ_max toward the
    others' contacts on frames where its human finger touches nothing."""
    force_feedforward: float = 0.0
    """Gain g of the contact-force feed-forward ``τ_i += g J_θ,i(θ)ᵀ F_i(t)`` (dimensionless; 0 = none):
    ``F_i`` is the demonstrated force the human finger π(i) applies to the object (split among the
    robot fingers sharing it, rotated into the EE frame, not scaled), ``J_θ,i`` the geometric
    Jacobian ∂c/∂θ (m/rad) of the pad centre of the analytic spine of ``hand`` at the tracked
    actuation. Where the sum would exceed the actuation limits the finger delivers the force closest to
    ``F_i`` that fits them (:func:`softact.retarget.stage2.feasible_force`)."""
    force_component: Literal["full", "normal"] = "normal"
    """Which part of the demonstrated contact forces is fed forward: ``full`` (normal + friction) or
    ``normal`` (each contact's component along the object normal, the demo's ``contact_normal``: the
    squeeze). A demo without ``contact_normal`` has no normals: ``normal`` then feeds forward the full
    forces and logs a warning."""
    pad_radius: float = 0.008
    """Radius of the fingertip pad, m: contact forces act through the pad centre, this far behind the
    fingertip point along the last capsule (at most the hand's ``tip_offset``)."""
    tracking_iterations: int = 3
    """Jacobian torque-control updates per frame (the quasi-static hand settles at once)."""
    tracking_gain: float = 1.0
    """Fraction of the fingertip error corrected per update (0, 1]."""
    damping: float = 0.02
    """Damped-least-squares damping μ of (J Jᵀ + μ² I), m/(N·m)."""
    max_step: float = 0.005
    """Largest fingertip error corrected in one update (the error is clamped to this norm), m."""
    max_backtracks: int = 2
    """Step halvings tried when an update would increase a finger's error."""
    stall_fallback: Literal["gradient", "hold"] = "gradient"
    """What a finger does when its damped-least-squares update (the step or one of its
    ``max_backtracks`` halvings) does not lower its error: ``gradient`` tries a projected-gradient
    step ``Δτ = d / ‖J_P‖_F²`` with the same halvings, ``d = P Jᵀ e`` (``e`` the clamped error, m; P
    zeroes the components that push a torque at its limit further; ``J_P`` the Jacobian's other
    columns, m/(N·m)), and takes it if it lowers the error by more than 1e-12 m; the finger holds
    only if that fails too. ``hold`` holds at once (the behaviour before 2026-12-18, which stalls
    short of the best reachable pose on unreachable targets). Either way the error never grows
    within a frame."""
    tolerance: float = 1e-5
    """Fingertip error below which a finger needs no further update this frame, m."""
    null_space_gain: float = 0.05
    """Pull of redundant torque toward the rest actuation per update, in the null space of J."""

    def __post_init__(self) -> None:
        require(self.contact_decay > 0, "contact_decay", f"must be > 0 1/m, got {self.contact_decay}")
        require(self.delta_max >= 0, "delta_max", f"must be >= 0 m, got {self.delta_max}")
        _length(self.delta_max, "delta_max", 0.015)
        require(self.epsilon > 0, "epsilon", f"must be > 0 N, got {self.epsilon}")
        require(self.force_feedforward >= 0, "force_feedforward", f"must be >= 0, got {self.force_feedforward}")
        require(self.force_component in ("full", "normal"), "force_component", f"must be 'full' or 'normal', got {self.force_component!r}")
        require(self.pad_radius >= 0, "pad_radius", f"must be >= 0 m, got {self.pad_radius}")
        require(self.tracking_iterations >= 1, "tracking_iterations", f"must be >= 1, got {self.tracking_iterations}")
        require(0 < self.tracking_gain <= 1, "tracking_gain", f"must be in (0, 1], got {self.tracking_gain}")
        require(self.damping > 0, "damping", f"must be > 0, got {self.damping}")
        require(self.max_step > 0, "max_step", f"must be > 0 m, got {self.max_step}")
        _length(self.max_step, "max_step", 0.005)
        require(self.tolerance >= 0, "tolerance", f"must be >= 0 m, got {self.tolerance}")
        _length(self.tolerance, "tolerance", 1e-5)
        require(self.max_backtracks >= 0, "max_backtracks", f"must be >= 0, got {self.max_backtracks}")
        require(self.stall_fallback in ("gradient", "hold"), "stall_fallback", f"must be 'gradient' or 'hold', got {self.stall_fallback!r}")
        require(0 <= self.null_space_gain <= 1, "null_space_gain", f"must be in [0, 1], got {self.null_space_gain}")


@dataclass(kw_only=True, frozen=True)
class RetargetConfig:
    """Everything ``softact retarget`` needs besides the demo."""

    method: Literal["softact", "kinematic"] = "softact"
    """``softact``: force-balanced allocation + contact refinement (as configured in stage1/stage2);
    ``kinematic``: fingertip-position mapping only (no force attribution, no refinement, no force
    feed-forward)."""
    seed: int = 0
    """Seed of the workspace sampling."""
    hand: SpineHandConfig = dataclasses.field(default_factory=SpineHandConfig)
    """The robot hand (quasi-static spine model parameters)."""
    stage1: Stage1Config = dataclasses.field(default_factory=Stage1Config)
    """Offline assignment."""
    stage2: Stage2Config = dataclasses.field(default_factory=Stage2Config)
    """Online refinement and tracking."""

    def __post_init__(self) -> None:
        require(self.stage2.pad_radius <= self.hand.tip_offset + 1e-12, "stage2.pad_radius",
                f"must be <= hand.tip_offset = {self.hand.tip_offset} m (the pad centre lies on the last capsule), got {self.stage2.pad_radius}")
        require(self.method in ("softact", "kinematic"), "method", f"must be 'softact' or 'kinematic', got {self.method!r}")
