"""Per-taxel force calibration: ``F̃ = a·bṽ/(1 − bṽ) + c`` with a dead zone, fitted by Levenberg–Marquardt.

Normalised units follow the paper (appendix C1): ``F̃ = F / 2.5 N`` and ``ṽ = v / 18000``. With the
dead zone, a taxel reports zero voltage until the normalised force exceeds ``c``; above it the
curve holds. Residuals are taken in normalised force: for a reading with voltage, model minus
measured force; for a zero-voltage reading, the amount by which the measured force exceeds the
dead zone (zero inside it). The fit without the dead zone fixes ``c = 0`` and fits every point to
the curve, zero-voltage ones included. ``error_pct`` is the mean absolute residual in percent of
the full-scale force (2.5 N).

CSV input (``softact writing calibrate DATA.csv``): a header row naming the columns ``taxel``
(integer id), ``voltage`` (raw counts, 0–18000) and ``force`` (N, >= 0; the paper presses 0–2.5 N);
other columns are ignored; repeated presses of a taxel are separate rows. 2.5 N is the calibration
protocol's range and the normalisation, not a limit of the force sensor (the ATI Mini45 reads
well beyond it) nor of the fitted curve, so forces above it are kept with a logged warning naming
the rows; negative forces and voltages outside 0–18000 (the ADC's range) are errors.

The calibration file is JSON, format ``softact-taxel-calibration/1``.
"""

from __future__ import annotations

import csv
import json
import logging
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy.optimize import least_squares

from softact.errors import InputError
from softact.fileio import write_json_atomic

log = logging.getLogger(__name__)

FORMAT = "softact-taxel-calibration/1"
FORCE_FULL_SCALE = 2.5
"""Force normalisation ``F̃ = F / 2.5`` N (the calibrated range)."""
VOLTAGE_FULL_SCALE = 18000.0
"""Voltage normalisation ``ṽ = v / 18000`` (raw ADC counts)."""
_ZERO_V = 1e-9


def curve(v: np.ndarray, a: float | np.ndarray, b: float | np.ndarray, c: float | np.ndarray) -> np.ndarray:
    """Normalised force ``a·bṽ/(1 − bṽ) + c`` at normalised voltage ``v`` (no dead-zone handling)."""
    bv = b * v
    return a * bv / (1.0 - bv) + c


def inverse_curve(f: np.ndarray, a: np.ndarray | float, b: np.ndarray | float, c: np.ndarray | float) -> np.ndarray:
    """Normalised voltage of normalised force ``f``: 0 inside the dead zone ``f <= c``, else the inverse curve."""
    y = np.maximum(f - c, 0.0) / a
    return y / (b * (1.0 + y))


def residuals(params: np.ndarray, v: np.ndarray, f: np.ndarray, dead_zone: bool) -> np.ndarray:
    """Normalised-force residuals of one taxel for ``params = (a, b[, c])`` (see module docstring)."""
    a, b = params[0], params[1]
    c = params[2] if dead_zone else 0.0
    denom = 1.0 - b * v
    # Outside the curve's domain (b·ṽ >= 1) return a large, smooth penalty so LM backs off.
    bad = denom <= 1e-3
    denom = np.where(bad, 1e-3, denom)
    pred = a * b * v / denom + c
    r = pred - f + np.where(bad, 10.0 * (b * v - 1.0 + 1e-3), 0.0)
    if dead_zone:
        zero = v <= _ZERO_V
        r = np.where(zero, np.maximum(f - c, 0.0), r)
    return r


@dataclass(frozen=True)
class TaxelFit:
    """Result of fitting one taxel.

    Attributes:
        taxel: Taxel id from the CSV.
        a, b, c: Dead-zone fit (normalised units).
        error_pct: Mean absolute residual of the dead-zone fit, % of full scale.
        a_nodz, b_nodz: Fit without dead zone (``c = 0``).
        error_pct_nodz: Mean absolute residual without dead zone, % of full scale.
        num_points: Points used; num_outliers: points rejected.
    """

    taxel: int
    a: float
    b: float
    c: float
    error_pct: float
    a_nodz: float
    b_nodz: float
    error_pct_nodz: float
    num_points: int
    num_outliers: int


def _fit_once(v: np.ndarray, f: np.ndarray, dead_zone: bool) -> np.ndarray:
    vmax = max(float(v.max()), 1e-6)
    best: np.ndarray | None = None
    best_cost = np.inf
    for b_frac in (0.3, 0.6, 0.85):
        b0 = b_frac / vmax
        x0 = [0.2, b0, 0.1] if dead_zone else [0.2, b0]
        res = least_squares(residuals, x0, args=(v, f, dead_zone), method="lm", max_nfev=2000)
        if res.cost < best_cost and np.all(np.isfinite(res.x)):
            best, best_cost = res.x, res.cost
    if best is None:
        raise RuntimeError("Levenberg–Marquardt failed from every start")
    return best


def robust_inliers(r: np.ndarray, keep: np.ndarray, outlier_sigma: float, min_scale: float = 0.01) -> np.ndarray:
    """Points whose residual lies within ``outlier_sigma`` robust standard deviations of the median.

    Centre and scale come from the currently kept points: ``m = median(r[keep])`` and
    ``s = max(1.4826·median(|r[keep] − m|), min_scale)``; a point is kept where ``|r − m| <= outlier_sigma·s``
    (the cut is centred where the MAD is, so a fit whose residuals share an offset keeps them).

    Args:
        r: ``(n,)`` residuals (normalised force). keep: ``(n,)`` bool, points used for centre and scale.
        outlier_sigma: Cut in robust standard deviations. min_scale: Floor of ``s`` (normalised force).
    """
    med = float(np.median(r[keep]))
    scale = max(1.4826 * float(np.median(np.abs(r[keep] - med))), min_scale)
    return np.abs(r - med) <= outlier_sigma * scale


def _check_physical(params: np.ndarray, taxel: int, v: np.ndarray, f: np.ndarray) -> None:
    """Raise InputError naming ``taxel`` unless the dead-zone fit meets :class:`TaxelCalibration`'s bounds.

    The loader needs finite ``a``, ``b`` > 0 and a finite ``c``; an unconstrained fit of data whose
    force does not rise with voltage ends outside them (e.g. ``a`` ≈ −1600), and writing it would
    give a file that ``load_calibration`` rejects.
    """
    a, b, c = (float(x) for x in params[:3])
    if np.isfinite(a) and np.isfinite(b) and np.isfinite(c) and a > 0 and b > 0:
        return
    on = v > _ZERO_V
    hint = ""
    if on.sum() >= 2 and np.ptp(v[on]) > 0 and np.ptp(f[on]) > 0:
        rho = float(np.corrcoef(v[on], f[on])[0, 1])
        if rho <= 0:
            hint = f"; force does not rise with voltage (correlation {rho:.2f} over the readings with voltage > 0): check the columns and the taxel's presses"
    raise InputError(f"taxel {taxel}: the fitted curve has a = {a:.6g}, b = {b:.6g}, c = {c:.6g}; a calibration needs finite "
                     f"a > 0 and b > 0 (force rising with voltage){hint}")


def fit_taxel(
    voltage: np.ndarray, force: np.ndarray, *, taxel: int = 0, outlier_sigma: float = 3.5, max_rounds: int = 3
) -> TaxelFit:
    """Fit one taxel with and without the dead zone, rejecting outliers of the dead-zone fit.

    Args:
        voltage: ``(n,)`` raw voltage, counts (0–18000).
        force: ``(n,)`` applied normal force, N.
        taxel: Id reported in the result.
        outlier_sigma: Points whose residual is farther than this many robust standard deviations
            (1.4826·MAD, at least 1 % of full scale) from the median residual are dropped and the
            fit repeated (:func:`robust_inliers`).
        max_rounds: Rounds of rejection.

    Raises:
        InputError: The dead-zone fit is not a physical curve (``a`` or ``b`` not finite and > 0,
            ``c`` not finite), which ``load_calibration`` would reject; the taxel is named.
    """
    v = np.asarray(voltage, float) / VOLTAGE_FULL_SCALE
    f = np.asarray(force, float) / FORCE_FULL_SCALE
    keep = np.ones(v.shape, bool)
    params = _fit_once(v, f, True)
    for _ in range(max_rounds):
        r = residuals(params, v, f, True)
        new_keep = robust_inliers(r, keep, outlier_sigma)
        if np.array_equal(new_keep, keep) or new_keep.sum() < 4:
            break
        keep = new_keep
        params = _fit_once(v[keep], f[keep], True)
    _check_physical(params, taxel, v[keep], f[keep])
    vk, fk = v[keep], f[keep]
    err = 100.0 * float(np.mean(np.abs(residuals(params, vk, fk, True))))
    nodz = _fit_once(vk, fk, False)
    err_nodz = 100.0 * float(np.mean(np.abs(residuals(nodz, vk, fk, False))))
    return TaxelFit(
        taxel=int(taxel), a=float(params[0]), b=float(params[1]), c=float(params[2]), error_pct=err,
        a_nodz=float(nodz[0]), b_nodz=float(nodz[1]), error_pct_nodz=err_nodz,
        num_points=int(keep.sum()), num_outliers=int((~keep).sum()),
    )


def read_calibration_csv(path: str | os.PathLike[str]) -> dict[int, tuple[np.ndarray, np.ndarray]]:
    """Read ``taxel,voltage,force`` rows into ``{taxel: (voltage counts (n,), force N (n,))}``.

    Forces above the 2.5 N calibrated range are kept and logged as a warning (file, first row,
    count and largest value); the fit's normalised force then exceeds 1.

    Raises:
        InputError: Missing file or column, a non-numeric or out-of-range value (a negative force,
            a voltage outside 0–18000 counts; file, column and row named), or a taxel with fewer
            than 4 readings.
    """
    p = Path(path)
    try:
        handle = p.open(newline="", encoding="utf-8")
    except OSError as exc:
        raise InputError(f"{p}: cannot open calibration CSV ({exc.strerror})") from exc
    data: dict[int, tuple[list[float], list[float]]] = {}
    above: list[tuple[int, float]] = []
    with handle:
        reader = csv.DictReader(handle)
        cols = [c.strip() for c in (reader.fieldnames or [])]
        reader.fieldnames = cols
        for need in ("taxel", "voltage", "force"):
            if need not in cols:
                raise InputError(f"{p}: missing column {need!r}; expected a header with columns taxel,voltage,force (got {cols})")
        for row_no, row in enumerate(reader, start=2):
            vals: dict[str, float] = {}
            for col in ("taxel", "voltage", "force"):
                raw = (row.get(col) or "").strip()
                try:
                    vals[col] = float(raw)
                except ValueError:
                    raise InputError(f"{p}: row {row_no}, column {col!r}: expected a number, got {raw!r}") from None
                if not np.isfinite(vals[col]):
                    raise InputError(f"{p}: row {row_no}, column {col!r}: value {raw!r} is not finite")
            if vals["taxel"] != int(vals["taxel"]) or vals["taxel"] < 0:
                raise InputError(f"{p}: row {row_no}, column 'taxel': expected a non-negative integer id, got {vals['taxel']}")
            if not 0.0 <= vals["voltage"] <= VOLTAGE_FULL_SCALE:
                raise InputError(f"{p}: row {row_no}, column 'voltage': expected raw counts in [0, 18000], got {vals['voltage']}")
            if vals["force"] < 0.0:
                raise InputError(f"{p}: row {row_no}, column 'force': expected a force >= 0 N, got {vals['force']}")
            if vals["force"] > FORCE_FULL_SCALE:
                above.append((row_no, vals["force"]))
            vs, fs = data.setdefault(int(vals["taxel"]), ([], []))
            vs.append(vals["voltage"])
            fs.append(vals["force"])
    if not data:
        raise InputError(f"{p}: no data rows under the header taxel,voltage,force")
    if above:
        row0, f0 = above[0]
        log.warning("%s: column 'force': %d row(s) above the %.1f N calibrated range (first: row %d, %.4g N; largest %.4g N); "
                    "kept, the fit extrapolates the normalisation F/%.1f N beyond 1",
                    p, len(above), FORCE_FULL_SCALE, row0, f0, max(f for _, f in above), FORCE_FULL_SCALE)
    out: dict[int, tuple[np.ndarray, np.ndarray]] = {}
    for tid, (vs, fs) in sorted(data.items()):
        v = np.asarray(vs)
        if (v > 0).sum() < 4:
            raise InputError(f"{p}: taxel {tid}: needs at least 4 readings with voltage > 0, got {(v > 0).sum()}")
        out[tid] = (v, np.asarray(fs))
    return out


@dataclass(frozen=True)
class TaxelCalibration:
    """Fitted calibration of a set of taxels, loadable by the tactile model.

    Taxels are addressed by id: with ``T`` taxels per pad (``rows·cols`` = 128), id ``T·p + j`` is
    taxel ``j`` (row-major) of pad ``p``, so ids 0–127 are pad 0, 128–255 pad 1 and 256–383 pad 2.
    A calibration may cover any subset of them (the paper shows taxel 71 alone); the tactile model
    applies each row to the taxel its id names and passes the others through uncalibrated.

    Attributes:
        taxels: ``(K,)`` distinct, non-negative taxel ids, ascending (:meth:`from_fits` sorts).
        a, b, c: ``(K,)`` dead-zone curve parameters (normalised units); ``a``, ``b`` > 0.
        error_pct: ``(K,)`` mean error with the dead zone, % of full scale.
        source: Where the calibration came from (its file), used in error messages.

    Raises:
        InputError: Arrays of different shapes, repeated, negative or unsorted ids, or a non-finite
            or non-positive ``a``/``b`` (the ids concerned and ``source`` named).
    """

    taxels: np.ndarray
    a: np.ndarray
    b: np.ndarray
    c: np.ndarray
    error_pct: np.ndarray
    source: str = field(default="taxel calibration", compare=False)

    def __post_init__(self) -> None:
        src = self.source
        ids = np.asarray(self.taxels)
        if ids.ndim != 1 or ids.size == 0 or not np.issubdtype(ids.dtype, np.integer):
            raise InputError(f"{src}: taxel ids: expected a non-empty 1-D integer array, got shape {ids.shape} of {ids.dtype}")
        for name in ("a", "b", "c", "error_pct"):
            arr = np.asarray(getattr(self, name))
            if arr.shape != ids.shape:
                raise InputError(f"{src}: {name!r}: expected shape {ids.shape} (one per taxel id), got {arr.shape}")
        if (ids < 0).any():
            raise InputError(f"{src}: taxel ids must be >= 0, got {ids[ids < 0].tolist()}")
        if np.any(np.diff(ids) <= 0):
            uniq, counts = np.unique(ids, return_counts=True)
            if (counts > 1).any():
                raise InputError(f"{src}: taxel ids repeated: {uniq[counts > 1].tolist()}")
            raise InputError(f"{src}: taxel ids must be ascending (use TaxelCalibration.from_fits), got {ids.tolist()}")
        for name in ("a", "b"):
            arr = np.asarray(getattr(self, name), float)
            bad = ~(np.isfinite(arr) & (arr > 0))
            if bad.any():
                raise InputError(f"{src}: {name!r} must be finite and > 0; taxel ids {ids[bad].tolist()} have {arr[bad].tolist()}")
        c = np.asarray(self.c, float)
        if not np.isfinite(c).all():
            raise InputError(f"{src}: 'c' must be finite; taxel ids {ids[~np.isfinite(c)].tolist()} are not")

    @property
    def num_taxels(self) -> int:
        """Number of calibrated taxels."""
        return int(self.taxels.size)

    def rows_of(self, ids: np.ndarray) -> np.ndarray:
        """Row of this calibration for each taxel id in ``ids`` (any shape), −1 where an id is not calibrated."""
        ids = np.asarray(ids, np.int64)
        pos = np.searchsorted(self.taxels, ids)
        found = pos < self.taxels.size
        found[found] = self.taxels[pos[found]] == ids[found]
        return np.where(found, pos, -1)

    def roundtrip(self, force: np.ndarray, rows: np.ndarray) -> np.ndarray:
        """Force → voltage (dead zone, curve) → integer ADC counts → reported force, all in N.

        Args:
            force: ``(..., T)`` true taxel forces, N.
            rows: Row of this calibration for each force, broadcast against ``force`` (e.g.
                ``(T,)`` or ``(pads, T)`` from :meth:`rows_of`); −1 passes that force through
                unchanged (an uncalibrated taxel).
        """
        force = np.asarray(force, float)
        rows = np.asarray(rows, np.int64)
        have = rows >= 0
        r = np.where(have, rows, 0)
        a, b, c = self.a[r], self.b[r], self.c[r]
        v = inverse_curve(force / FORCE_FULL_SCALE, a, b, c)
        counts = np.round(v * VOLTAGE_FULL_SCALE)
        vq = counts / VOLTAGE_FULL_SCALE
        reported = np.where(counts > 0, curve(vq, a, b, c), 0.0) * FORCE_FULL_SCALE
        return np.where(have, reported, force)

    @classmethod
    def from_fits(cls, fits: list[TaxelFit], source: str = "taxel calibration") -> TaxelCalibration:
        """Collect per-taxel fits (any order) into a calibration (``source`` names it in errors)."""
        fits = sorted(fits, key=lambda t: t.taxel)
        return cls(
            taxels=np.array([t.taxel for t in fits], dtype=np.int64),
            a=np.array([t.a for t in fits], float), b=np.array([t.b for t in fits], float), c=np.array([t.c for t in fits], float),
            error_pct=np.array([t.error_pct for t in fits], float), source=source,
        )


def fits_to_json(fits: list[TaxelFit]) -> dict[str, object]:
    """JSON document of a calibration: per taxel ``a``, ``b``, ``c``, ``error_pct`` and the no-dead-zone fit."""
    return {
        "format": FORMAT,
        "force_full_scale_n": FORCE_FULL_SCALE,
        "voltage_full_scale": VOLTAGE_FULL_SCALE,
        "taxels": [
            {
                "taxel": t.taxel, "a": t.a, "b": t.b, "c": t.c, "error_pct": t.error_pct,
                "no_dead_zone": {"a": t.a_nodz, "b": t.b_nodz, "error_pct": t.error_pct_nodz},
                "num_points": t.num_points, "num_outliers": t.num_outliers,
            }
            for t in sorted(fits, key=lambda t: t.taxel)
        ],
    }


def save_calibration(path: str | os.PathLike[str], fits: list[TaxelFit]) -> Path:
    """Write the calibration JSON atomically, after checking it the way :func:`load_calibration` will.

    Raises:
        InputError: Fits that :class:`TaxelCalibration` rejects (repeated ids, non-positive
            ``a``/``b``; ids named); nothing is written then.
    """
    TaxelCalibration.from_fits(list(fits), source=str(path))
    return write_json_atomic(path, fits_to_json(fits))


def load_calibration(path: str | os.PathLike[str]) -> TaxelCalibration:
    """Load a ``softact-taxel-calibration/1`` file.

    Raises:
        InputError: Unreadable file, wrong format tag, a taxel entry missing ``a``/``b``/``c``, or
            inconsistent entries (repeated or negative ids, non-positive ``a``/``b``; ids named).
    """
    p = Path(path)
    try:
        doc = json.loads(p.read_text(encoding="utf-8"))
    except OSError as exc:
        raise InputError(f"{p}: cannot read calibration file ({exc.strerror})") from exc
    except json.JSONDecodeError as exc:
        raise InputError(f"{p}: not valid JSON ({exc})") from exc
    if not isinstance(doc, dict) or doc.get("format") != FORMAT:
        raise InputError(f"{p}: key 'format': expected {FORMAT!r}, got {doc.get('format') if isinstance(doc, dict) else doc!r}")
    entries = doc.get("taxels")
    if not isinstance(entries, list) or not entries:
        raise InputError(f"{p}: key 'taxels': expected a non-empty list of taxel entries")
    fits = []
    for i, e in enumerate(entries):
        try:
            fits.append(TaxelFit(taxel=int(e["taxel"]), a=float(e["a"]), b=float(e["b"]), c=float(e["c"]),
                                 error_pct=float(e.get("error_pct", float("nan"))), a_nodz=float("nan"), b_nodz=float("nan"),
                                 error_pct_nodz=float("nan"), num_points=0, num_outliers=0))
        except (KeyError, TypeError, ValueError) as exc:
            raise InputError(f"{p}: taxels[{i}]: expected numeric keys taxel, a, b, c ({exc})") from exc
    return TaxelCalibration.from_fits(fits, source=str(p))


def synthetic_calibration_data(
    rng: np.random.Generator, a: float, b: float, c: float, *, n: int = 60, noise: float = 0.005, outliers: int = 0
) -> tuple[np.ndarray, np.ndarray]:
    """Presses of one taxel with known parameters: force readings on 0–2.5 N, voltage from the curve.

    The protocol presses up to the 2.5 N calibrated range as the reference sensor reads it, so
    every returned force reading lies in [0, 2.5] N: a press whose noisy reading would exceed
    full scale is pressed again (its true force and noise drawn anew), as an operator stopping at
    the range would do. The true forces are otherwise uniform on 0–2.5 N.

    Args:
        rng: Generator.
        a, b, c: True parameters (normalised units).
        n: Number of presses.
        noise: Std of normalised-force noise added to the applied force reading.
        outliers: Presses replaced by off-centre ones (force reading 40–80 % low).

    Returns:
        ``(voltage counts (n,), force N (n,))``.
    """
    f_true = rng.uniform(0.0, 1.0, n)
    f_meas = np.clip(f_true + noise * rng.standard_normal(n), 0.0, None)
    over = np.flatnonzero(f_meas > 1.0)
    while over.size:  # re-press the readings above full scale (terminates: P(over) < 1/2 per try)
        f_true[over] = rng.uniform(0.0, 1.0, over.size)
        f_meas[over] = np.clip(f_true[over] + noise * rng.standard_normal(over.size), 0.0, None)
        over = over[f_meas[over] > 1.0]
    v = np.round(inverse_curve(f_true, a, b, c) * VOLTAGE_FULL_SCALE)
    if outliers:
        idx = rng.choice(np.flatnonzero(v > 0), size=outliers, replace=False)
        f_meas[idx] *= rng.uniform(0.2, 0.6, outliers)
    return v, f_meas * FORCE_FULL_SCALE
