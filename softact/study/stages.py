"""Resumable pipeline stages: a config file per stage and an atomic completion marker.

Each stage runs in its own folder. Before it starts, ``stage.json`` records its name, the hash of
its specification (config values plus the hashes of the stages it reads from) and the
specification itself. When the stage function returns, ``DONE.json`` is written atomically (temp
file + rename) with the same hash, the wall time and the stage's small result. A later run:

- skips a stage whose ``DONE.json`` carries the same hash (its outputs are complete);
- redoes a stage whose marker or partial folder carries another hash (the folder is emptied
  first), and so every stage downstream of it, since their specifications contain its hash;
- hands ``resume=True`` to a stage whose folder holds a partial run of the same hash and no
  marker (the training stage continues from its checkpoint; others simply overwrite).
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import shutil
import time
from collections.abc import Callable
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

from softact.fileio import write_json_atomic

log = logging.getLogger(__name__)

MARKER = "DONE.json"
"""Completion marker of a stage folder."""
STAGE_FILE = "stage.json"
"""Specification of a stage folder, written before the stage starts."""


def spec_hash(spec: dict[str, Any]) -> str:
    """Stable 16-hex-digit hash of a JSON-serialisable specification."""
    text = json.dumps(spec, sort_keys=True, default=str, separators=(",", ":"))
    return hashlib.sha256(text.encode("utf-8")).hexdigest()[:16]


def file_digest(path: str | Path) -> str:
    """SHA-256 of a file's bytes (16 hex digits), to make input files part of a stage's hash."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()[:16]


@dataclass
class StageRecord:
    """What happened to one stage in this run."""

    name: str
    """Stage label, e.g. ``retarget/softact/seed0``."""
    directory: Path
    """Stage folder."""
    hash: str
    """Specification hash."""
    ran: bool
    """False when it was skipped as already complete."""
    seconds: float
    """Wall time of the stage when it ran (this run or, if skipped, the run that completed it), s."""
    cpu_seconds: float = 0.0
    """CPU time of this process during the stage (all its threads) and of the child processes it waited for, s."""
    resumed: bool = False
    """True when a partial run of the same specification was continued."""


def _children_cpu() -> float:
    """User + system CPU seconds of this process's terminated, waited-for child processes (e.g. FEM replay workers)."""
    t = os.times()
    return t.children_user + t.children_system


class StageRunner:
    """Runs stages with markers and records what ran (``records``)."""

    def __init__(self) -> None:
        self.records: list[StageRecord] = []

    def run(self, name: str, directory: str | Path, spec: dict[str, Any],
            fn: Callable[[Path, bool], dict[str, Any] | None]) -> tuple[dict[str, Any], str]:
        """Run ``fn(directory, resume)`` unless the stage is complete with the same ``spec``.

        Args:
            name: Stage label (for logs and records).
            directory: Stage folder (created).
            spec: JSON-serialisable specification; its hash identifies the stage's outputs.
            fn: The stage body; returns a small JSON-serialisable result stored in the marker.

        Returns:
            ``(result, hash)``: the stage's result (from the marker when skipped) and its hash.
        """
        folder = Path(directory)
        h = spec_hash(spec)
        marker = folder / MARKER
        if marker.is_file():
            done = json.loads(marker.read_text(encoding="utf-8"))
            if done.get("hash") == h:
                log.info("stage %s: complete (hash %s), skipped", name, h)
                self.records.append(StageRecord(name, folder, h, False, float(done.get("seconds", 0.0)),
                                                float(done.get("cpu_seconds", 0.0))))
                return dict(done.get("result") or {}), h
            log.warning("stage %s: its specification changed since it completed (hash %s -> %s); redoing it",
                        name, done.get("hash"), h)
        resume = False
        if folder.exists():
            previous = folder / STAGE_FILE
            same = previous.is_file() and json.loads(previous.read_text(encoding="utf-8")).get("hash") == h
            if same and not marker.is_file():
                resume = True
                log.info("stage %s: continuing a partial run of the same specification", name)
            else:
                shutil.rmtree(folder)
        folder.mkdir(parents=True, exist_ok=True)
        write_json_atomic(folder / STAGE_FILE, {"stage": name, "hash": h, "spec": spec})
        log.info("stage %s: running (hash %s)", name, h)
        t0, c0, k0 = time.perf_counter(), time.process_time(), _children_cpu()
        result = dict(fn(folder, resume) or {})
        seconds, children = time.perf_counter() - t0, _children_cpu() - k0
        cpu = time.process_time() - c0 + children
        load = os.getloadavg()[0] if hasattr(os, "getloadavg") else None
        write_json_atomic(marker, {"stage": name, "hash": h, "seconds": seconds, "cpu_seconds": cpu,
                                   "children_cpu_seconds": children, "load_average": load, "result": result,
                                   "finished": datetime.now(timezone.utc).isoformat(timespec="seconds")})
        log.info("stage %s: done in %.1f s (%.1f s CPU)", name, seconds, cpu)
        self.records.append(StageRecord(name, folder, h, True, seconds, cpu, resumed=resume))
        return result, h
