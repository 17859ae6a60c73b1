"""Atomic output: permissions follow the umask, data is synced, a failure leaves nothing."""

from __future__ import annotations

import os
import stat
from pathlib import Path

import numpy as np
import pytest

from softact.fileio import atomic_path, current_umask, save_npz_atomic, write_text_atomic


@pytest.mark.parametrize(("mask", "mode"), [(0o022, 0o644), (0o077, 0o600), (0o002, 0o664)])
def test_atomic_outputs_get_the_umask_permissions(tmp_path: Path, mask: int, mode: int) -> None:
    """Files written atomically have mode 0o666 & ~umask, like a plain open(), not mkstemp's 0o600."""
    old = os.umask(mask)
    try:
        assert current_umask() == mask
        a = write_text_atomic(tmp_path / "a.txt", "x")
        b = save_npz_atomic(tmp_path / "b.npz", {"x": np.arange(3)})
        plain = tmp_path / "plain.txt"
        plain.write_text("x")
    finally:
        os.umask(old)
    for p in (a, b, plain):
        assert stat.S_IMODE(p.stat().st_mode) == mode, p


def test_atomic_path_syncs_before_the_rename(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """The temporary file is fsynced before os.replace puts it in place."""
    events: list[str] = []
    real_fsync, real_replace = os.fsync, os.replace
    monkeypatch.setattr(os, "fsync", lambda fd: (events.append("fsync"), real_fsync(fd))[1])
    monkeypatch.setattr(os, "replace", lambda a, b: (events.append("replace"), real_replace(a, b))[1])
    write_text_atomic(tmp_path / "a.txt", "hello")
    assert "fsync" in events and events.index("fsync") < events.index("replace")
    assert (tmp_path / "a.txt").read_text() == "hello"


def test_failed_write_leaves_no_file(tmp_path: Path) -> None:
    """An exception inside atomic_path removes the temporary file and leaves the target absent."""
    with pytest.raises(RuntimeError):
        with atomic_path(tmp_path / "out.txt") as tmp:
            tmp.write_text("partial")
            raise RuntimeError("boom")
    assert list(tmp_path.iterdir()) == []
