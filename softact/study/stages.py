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

A specification may include :func:`code_digest` of the modules its stage runs, so that a code
change redoes the stage. The digest covers the code, not its formatting: comments, docstrings
and blank lines are left out, so editing them redoes nothing.
"""

from __future__ import annotations

import ast
import functools
import hashlib
import importlib.util
import json
import logging
import os
import shutil
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

from softact.errors import InputError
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


def _strip_docstrings(tree: ast.AST) -> ast.AST:
    """``tree`` without the docstrings of its module, classes and functions (in place)."""
    for node in ast.walk(tree):
        if isinstance(node, (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)):
            body = node.body
            if body and isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant) \
                    and isinstance(body[0].value.value, str):
                node.body = body[1:] or [ast.Pass()]
    return tree


def _module_file(name: str, package_root: Path, package: str) -> Path | None:
    """Source file of module ``name`` (dotted) of ``package``, or None when it is not one of its modules."""
    parts = name.split(".")
    if parts[0] != package:
        return None
    base = package_root.joinpath(*parts[1:])
    for candidate in (base / "__init__.py", base.with_suffix(".py")):
        if candidate.is_file():
            return candidate
    return None


def _imported_modules(tree: ast.AST, module: str, is_package: bool) -> set[str]:
    """Dotted names a module's ``import`` statements (anywhere in it, function-local too) may load."""
    names: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:  # relative import
                anchor = module.split(".")
                anchor = anchor[: len(anchor) - node.level + (1 if is_package else 0)]
                base = ".".join(anchor + ([node.module] if node.module else []))
            else:
                base = node.module or ""
            names.add(base)
            names.update(f"{base}.{alias.name}" for alias in node.names)  # ``from pkg import submodule``
    return names


@functools.lru_cache(maxsize=64)
def _digest_cached(modules: tuple[str, ...], shallow: tuple[str, ...], package: str, root: str,
                   stamp: str) -> tuple[str, tuple[str, ...]]:
    package_root = Path(root)

    def parse(path: Path) -> ast.Module:
        return ast.parse(path.read_text(encoding="utf-8"), filename=str(path))

    todo = list(modules)
    trees: dict[str, ast.Module] = {m: parse(f) for m in shallow if (f := _module_file(m, package_root, package)) is not None}
    while todo:
        name = todo.pop()
        parts = name.split(".")
        for i in range(1, len(parts) + 1):  # importing a.b.c runs a/__init__ and a/b/__init__ first
            sub = ".".join(parts[:i])
            if sub in trees:
                continue
            path = _module_file(sub, package_root, package)
            if path is None:
                continue
            trees[sub] = parse(path)
            todo.extend(_imported_modules(trees[sub], sub, path.name == "__init__.py"))
    h = hashlib.sha256()
    for name in sorted(trees):
        h.update(name.encode("utf-8") + b"\0" + ast.dump(_strip_docstrings(trees[name])).encode("utf-8") + b"\0")
    return h.hexdigest()[:16], tuple(sorted(trees))


def code_modules(modules: Sequence[str], *, shallow: Sequence[str] = (), package: str = "softact") -> list[str]:
    """The modules of ``package`` that ``modules`` (dotted names) import, directly or through each other.

    Imports are read from the source (every ``import`` statement, function-local ones too), so the
    set is what the modules may load, whatever runs. Importing a module runs its parent packages'
    ``__init__`` first, so those are included with their own imports. Other packages are left out.
    Modules of ``shallow`` are included without what they import.
    """
    return list(_code(modules, shallow, package)[1])


def code_digest(modules: Sequence[str], *, shallow: Sequence[str] = (), package: str = "softact") -> str:
    """16-hex-digit digest of the code of ``modules`` and of every module of ``package`` they import
    (:func:`code_modules`), to make the code part of a stage's specification.

    Each file is hashed as its syntax tree without docstrings (``ast.dump``), so comments,
    docstrings, blank lines and formatting do not change the digest; any change to the code does.
    The syntax tree's form can change between Python versions, and so the digest.

    Args:
        modules: Dotted module names, hashed with the modules of ``package`` they import.
        shallow: Dotted module names hashed without their imports (e.g. a module that imports
            everything but whose own code is what matters).
        package: The package whose modules are followed.

    Raises:
        InputError: A module of ``modules`` or ``shallow`` is not in ``package``.
    """
    return _code(modules, shallow, package)[0]


def _code(modules: Sequence[str], shallow: Sequence[str], package: str) -> tuple[str, tuple[str, ...]]:
    spec = importlib.util.find_spec(package)
    if spec is None or not spec.submodule_search_locations:
        raise InputError(f"code digest: package {package!r} not found")
    root = Path(next(iter(spec.submodule_search_locations)))
    for m in (*modules, *shallow):
        if _module_file(m, root, package) is None:
            raise InputError(f"code digest: {m!r} is not a module of {package} (in {root})")
    # The files' bytes key the cache (parsing is the slow part), so an edited file is parsed again.
    raw = hashlib.sha256()
    for path in sorted(root.rglob("*.py")):
        raw.update(str(path).encode("utf-8") + b"\0" + path.read_bytes() + b"\0")
    stamp = raw.hexdigest()
    return _digest_cached(tuple(sorted(set(modules))), tuple(sorted(set(shallow))), package, str(root), stamp)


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
