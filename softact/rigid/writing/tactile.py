"""Curved fingertip tactile pads: taxel layout, mass–spring–damper sensors, signal processing.

A pad is a patch of a sphere of radius ``pad_radius`` carrying ``rows × cols`` (16 × 8 = 128)
taxels. Each taxel is a hemisphere of radius ``taxel_radius`` centred on the sphere; the pitch
is larger than the taxel diameter, so the gaps between hemispheres are dead zones an object can
press into without loading any taxel (the MuJoCo "hemispheres on rods" of the paper, Fig. 4c).

Each taxel is a normal force sensor modelled as a mass–spring–damper driven by the normal
component ``u`` of the contact force the simulator computes on its hemisphere::

    m ẍ + c ẋ + k x = u,    reading = k x   (N, equal to u at steady state)

discretised exactly (zero-order hold on ``u``) so a step input follows the analytic response.
:class:`TactileProcessor` turns readings into the observations of the paper: per taxel
quantisation and scaling (optionally through a voltage calibration with a dead zone), a fixed
activation threshold, contact position = mean world position of the active taxels, contact force
= vector sum of the active normal forces, and on dropout the last valid position held for
``hold_frames`` frames.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg

from softact.config import require
from softact.errors import InputError
from softact.rigid.writing.calibration import TaxelCalibration


@dataclass(kw_only=True, frozen=True)
class TactileConfig:
    """Geometry, sensor dynamics and signal processing of one fingertip pad (all pads equal)."""

    rows: int = 16
    """Taxels along the finger (distal direction)."""
    cols: int = 8
    """Taxels across the finger (lateral direction)."""
    pad_radius: float = 0.010
    """Radius of curvature of the pad sphere, m."""
    pitch: float = 0.0008
    """Centre-to-centre spacing of taxels along the pad surface, m."""
    taxel_radius: float = 0.0003
    """Radius of each taxel hemisphere, m (``2·taxel_radius < pitch`` leaves dead-zone gaps)."""
    contact_stiffness: float = 300.0
    """Penalty stiffness of an object pressing one taxel hemisphere, N/m."""
    contact_damping: float = 0.3
    """Penalty damping of the taxel contact along its normal, N·s/m."""
    sensor_mass: float = 1.0e-3
    """Moving mass of one taxel's mass–spring–damper, kg."""
    sensor_stiffness: float = 400.0
    """Spring of one taxel's mass–spring–damper, N/m."""
    sensor_damping: float = 0.9
    """Damper of one taxel's mass–spring–damper, N·s/m (0.9 with the defaults is ζ ≈ 0.71)."""
    threshold: float = 0.01
    """Activation threshold on a processed taxel force, N."""
    hold_frames: int = 20
    """Frames the last valid contact position is held after all taxels of a pad go inactive."""
    force_resolution: float = 2.5 / 4096
    """Quantisation step of a taxel force, N (12-bit over the 2.5 N range); 0 disables."""
    force_scale: float = 1.0
    """Gain applied to every quantised taxel force (empirical scale factor)."""
    force_range: float = 2.5
    """Saturation of one taxel force, N (the calibrated range of the real sensor)."""

    def __post_init__(self) -> None:
        require(self.rows >= 1 and self.cols >= 1, "rows", f"rows and cols must be >= 1, got {self.rows}x{self.cols}")
        for name in ("pad_radius", "pitch", "taxel_radius", "contact_stiffness", "sensor_mass", "sensor_stiffness", "force_range"):
            require(getattr(self, name) > 0, name, f"must be > 0, got {getattr(self, name)}")
        for name in ("contact_damping", "sensor_damping", "threshold", "force_resolution", "force_scale"):
            require(getattr(self, name) >= 0, name, f"must be >= 0, got {getattr(self, name)}")
        require(2 * self.taxel_radius < self.pitch, "taxel_radius", f"2*taxel_radius must be < pitch ({self.pitch} m) to leave dead zones")
        require(self.hold_frames >= 0, "hold_frames", f"must be >= 0, got {self.hold_frames}")
        span_rows = self.rows * self.pitch / self.pad_radius
        require(span_rows < np.pi, "pitch", f"rows*pitch/pad_radius = {span_rows:.2f} rad must be < pi")

    @property
    def num_taxels(self) -> int:
        """Taxels per pad (``rows * cols``)."""
        return self.rows * self.cols


def taxel_layout(cfg: TactileConfig) -> tuple[np.ndarray, np.ndarray]:
    """Taxel centres and normals in the pad frame.

    The pad frame has x = outward pad normal at the pad apex, y = along the finger (distal),
    z = across the finger; the origin is the centre of the pad sphere, so the apex is at
    ``(pad_radius, 0, 0)``. Taxel (r, c) sits at arc angles ``α`` (about z, along) and ``β``
    (about y, across) spaced by ``pitch / pad_radius`` and centred on the apex.

    Returns:
        ``(centres (T, 3) m, normals (T, 3) unit)`` with ``T = rows*cols``, row-major.
    """
    step = cfg.pitch / cfg.pad_radius
    alpha = (np.arange(cfg.rows) - (cfg.rows - 1) / 2) * step
    beta = (np.arange(cfg.cols) - (cfg.cols - 1) / 2) * step
    a, b = np.meshgrid(alpha, beta, indexing="ij")
    normals = np.stack([np.cos(a) * np.cos(b), np.sin(a) * np.cos(b), np.sin(b)], axis=-1).reshape(-1, 3)
    return cfg.pad_radius * normals, normals


class TaxelSensors:
    """Batched mass–spring–damper taxels, exactly discretised for a fixed time step.

    Args:
        cfg: Sensor parameters.
        shape: Leading shape of the taxel batch, e.g. ``(num_envs, 3, 128)``.
        dt: Time step, s.
    """

    def __init__(self, cfg: TactileConfig, shape: tuple[int, ...], dt: float) -> None:
        require(dt > 0, "dt", f"must be > 0 s, got {dt}")
        m, c, k = cfg.sensor_mass, cfg.sensor_damping, cfg.sensor_stiffness
        a = np.array([[0.0, 1.0], [-k / m, -c / m]])
        bvec = np.array([0.0, 1.0 / m])
        # Exact zero-order-hold discretisation via the augmented matrix exponential.
        aug = np.zeros((3, 3))
        aug[:2, :2] = a
        aug[:2, 2] = bvec
        e = scipy.linalg.expm(aug * dt)
        self._ad = e[:2, :2]
        self._bd = e[:2, 2]
        self._k = k
        self.state = np.zeros((*shape, 2))
        """Displacement (m) and velocity (m/s) of every taxel mass, ``(*shape, 2)``."""

    def reset(self, mask: np.ndarray | None = None) -> None:
        """Zero the state of all taxels, or of the batch entries where ``mask`` (leading dims) is true."""
        if mask is None:
            self.state[...] = 0.0
        else:
            self.state[mask] = 0.0

    def step(self, normal_force: np.ndarray) -> np.ndarray:
        """Advance one step under a held normal force and return the readings ``k·x``, N.

        Args:
            normal_force: ``(*shape,)`` compressive normal force on each taxel, N.
        """
        x = self.state
        new = x @ self._ad.T + normal_force[..., None] * self._bd
        self.state = new
        return self._k * new[..., 0]


@dataclass(frozen=True)
class TactileFrame:
    """Processed contact of every pad for one frame (leading batch dims ``B``, ``F`` pads).

    Attributes:
        position: ``(*B, F, 3)`` contact position (mean of active taxels, or held), world m.
        force: ``(*B, F, 3)`` vector sum of active taxel normal forces, world N (force the pad
            exerts on the object).
        magnitude: ``(*B, F)`` norm of ``force``, N.
        in_contact: ``(*B, F)`` true where at least one taxel is active this frame.
        valid: ``(*B, F)`` true where ``position`` is current or held (within ``hold_frames``).
        active: ``(*B, F, T)`` active-taxel mask.
        pressure_centre: ``(*B, F, 3)`` force-weighted mean of the active taxel positions (the
            centre of pressure), world m; equals ``position`` where the pad has no active taxel.
    """

    position: np.ndarray
    force: np.ndarray
    magnitude: np.ndarray
    in_contact: np.ndarray
    valid: np.ndarray
    active: np.ndarray
    pressure_centre: np.ndarray


class TactileProcessor:
    """Signal processing from raw taxel readings to contact position and force.

    Args:
        cfg: Threshold, hold, quantisation and scale.
        shape: Leading batch shape of the pads, e.g. ``(num_envs, 3)``; the last entry is the
            number of pads (``()`` is one pad).
        calibration: Optional per-taxel voltage calibration; each calibrated force is sent
            through that taxel's voltage response (dead zone included), quantised to integer ADC
            counts and mapped back with the fitted curve, as the real pipeline would report it.
            Rows apply by taxel id (id ``T·p + j`` is taxel ``j`` of pad ``p``, ``T`` =
            ``cfg.num_taxels``); taxels without a row (a partial calibration) are conditioned as
            without a calibration (quantised to ``force_resolution``).

    Raises:
        InputError: A calibration id that addresses no taxel of ``pads × T`` (a calibration for
            another layout), the calibration's source and the ids named.
    """

    def __init__(self, cfg: TactileConfig, shape: tuple[int, ...], calibration: TaxelCalibration | None = None) -> None:
        self.cfg = cfg
        self.shape = shape
        self.calibration = calibration
        T = cfg.num_taxels
        pads = shape[-1] if shape else 1
        self._calib_rows: np.ndarray | None = None
        """``(pads, T)`` calibration row of each taxel (−1: uncalibrated), or ``(T,)`` when ``shape`` is ``()``."""
        if calibration is not None:
            extra = calibration.taxels[calibration.taxels >= pads * T]
            if extra.size:
                raise InputError(
                    f"{calibration.source}: taxel ids {extra.tolist()} address no taxel of {pads} pad(s) x {T} taxels "
                    f"(ids 0..{pads * T - 1}; id {T}*p + j is taxel j of pad p)"
                )
            rows = calibration.rows_of(np.arange(pads * T).reshape(pads, T))
            self._calib_rows = rows if shape else rows[0]
        self._last_pos = np.zeros((*shape, 3))
        self._age = np.full(shape, cfg.hold_frames + 1, dtype=np.int64)

    def reset(self, mask: np.ndarray | None = None) -> None:
        """Forget held positions (all pads, or where ``mask`` over the leading dims is true)."""
        if mask is None:
            self._last_pos[...] = 0.0
            self._age[...] = self.cfg.hold_frames + 1
        else:
            self._last_pos[mask] = 0.0
            self._age[mask] = self.cfg.hold_frames + 1

    def condition(self, readings: np.ndarray) -> np.ndarray:
        """Quantise, scale and saturate raw taxel forces ``(*shape, T)`` (N) as the sensor reports them."""
        f = np.clip(readings, 0.0, self.cfg.force_range)
        q = f
        if self.cfg.force_resolution > 0:
            q = np.round(f / self.cfg.force_resolution) * self.cfg.force_resolution
        if self.calibration is not None and self._calib_rows is not None:
            rows = self._calib_rows
            q = np.where(rows >= 0, self.calibration.roundtrip(f, rows), q)
        return q * self.cfg.force_scale

    def process(self, readings: np.ndarray, taxel_pos: np.ndarray, taxel_normal: np.ndarray, mask: np.ndarray | None = None) -> TactileFrame:
        """Turn one frame of raw readings into contact position and force.

        Args:
            readings: ``(*shape, T)`` raw taxel forces, N.
            taxel_pos: ``(*shape, T, 3)`` taxel centres, world m.
            taxel_normal: ``(*shape, T, 3)`` outward taxel normals, world.
            mask: Optional boolean array over the leading dims of ``shape``; only those entries
                advance their hold state (the others are returned from their current state).
        """
        f = self.condition(readings)
        active = f > self.cfg.threshold
        count = active.sum(axis=-1)
        in_contact = count > 0
        # Inactive taxels contribute exact zeros (np.where, not a 0/1 weight: a non-finite reading
        # of a diverged scene times 0 would still be NaN and poison the pad's sums).
        fw = np.where(active, f, 0.0)
        mean_pos = np.where(active[..., None], taxel_pos, 0.0).sum(axis=-2) / np.maximum(count, 1)[..., None]
        # A taxel's outward normal points into the touched object: the pad pushes along it.
        force = (fw[..., None] * taxel_normal).sum(axis=-2)
        age = np.where(in_contact, 0, self._age + 1)
        last = np.where(in_contact[..., None], mean_pos, self._last_pos)
        if mask is not None:
            m = np.asarray(mask, bool).reshape(mask.shape + (1,) * (age.ndim - np.ndim(mask)))
            age = np.where(m, age, self._age)
            last = np.where(m[..., None], last, self._last_pos)
        self._age, self._last_pos = age, last
        valid = self._age <= self.cfg.hold_frames
        position = np.where(valid[..., None], self._last_pos, 0.0)
        fsum = fw.sum(axis=-1)
        cop = (fw[..., None] * np.where(active[..., None], taxel_pos, 0.0)).sum(axis=-2) / np.maximum(fsum, 1e-12)[..., None]
        return TactileFrame(
            position=position,
            force=force,
            magnitude=np.linalg.norm(force, axis=-1),
            in_contact=in_contact,
            valid=valid,
            active=active,
            pressure_centre=np.where((fsum > 0)[..., None], cop, position),
        )



def capsule_penetration(points: np.ndarray, seg_a: np.ndarray, seg_b: np.ndarray, radius: float | np.ndarray, taxel_radius: float) -> tuple[np.ndarray, np.ndarray]:
    """Penetration of taxel hemispheres into a capsule (the pen body).

    Args:
        points: ``(..., T, 3)`` taxel centres, m.
        seg_a, seg_b: ``(..., 3)`` end points of the capsule axis, m.
        radius: Capsule radius, m, broadcast against the leading dims.
        taxel_radius: Hemisphere radius, m.

    Returns:
        ``(depth (..., T) m, >= 0, direction (..., T, 3))`` where ``direction`` is the unit vector
        from the closest axis point to the taxel centre (the push direction on the taxel).
    """
    a = seg_a[..., None, :]
    ab = (seg_b - seg_a)[..., None, :]
    s = np.clip(((points - a) * ab).sum(-1) / np.maximum((ab * ab).sum(-1), 1e-18), 0.0, 1.0)
    closest = a + s[..., None] * ab
    d = points - closest
    dist = np.linalg.norm(d, axis=-1)
    direction = d / np.maximum(dist, 1e-12)[..., None]
    r = np.asarray(radius)[..., None] if np.ndim(radius) else radius
    depth = np.maximum(r + taxel_radius - dist, 0.0)
    return depth, direction
