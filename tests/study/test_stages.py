"""Stage code digests: they follow a package's imports and ignore comments, docstrings and formatting."""

from __future__ import annotations

import importlib
import textwrap
from pathlib import Path

import pytest

from softact.errors import InputError
from softact.study.stages import code_digest, code_modules


def _write(root: Path, files: dict[str, str]) -> None:
    for rel, text in files.items():
        path = root / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(textwrap.dedent(text))


@pytest.fixture()
def pkg(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """A throw-away package ``dgpkg``: ``a`` imports ``b`` (at module level) and ``sub.c`` (in a function); ``d`` is not imported."""
    root = tmp_path / "dgpkg"
    _write(root, {
        "__init__.py": '"""Package."""\n',
        "a.py": '''\
            """Module a."""
            import json
            from dgpkg import b

            def f(x):
                """Docstring."""
                from .sub.c import g
                return g(b.h(x))  # a comment
            ''',
        "b.py": "def h(x):\n    return x + 1\n",
        "sub/__init__.py": "",
        "sub/c.py": "def g(x):\n    return 2 * x\n",
        "d.py": "VALUE = 1\n",
    })
    monkeypatch.syspath_prepend(str(tmp_path))
    importlib.invalidate_caches()
    return root


def test_code_modules_follow_imports(pkg: Path) -> None:
    """A module's set holds what it imports (function-local and relative too) and parent packages, not other packages."""
    assert code_modules(["dgpkg.a"], package="dgpkg") == ["dgpkg", "dgpkg.a", "dgpkg.b", "dgpkg.sub", "dgpkg.sub.c"]
    assert code_modules(["dgpkg.b"], shallow=["dgpkg.a"], package="dgpkg") == ["dgpkg", "dgpkg.a", "dgpkg.b"]


def test_code_digest_changes_with_code_not_with_comments(pkg: Path) -> None:
    """Editing comments, docstrings or blank lines keeps the digest; editing code, even in an imported module, changes it."""
    base = code_digest(["dgpkg.a"], package="dgpkg")
    a = pkg / "a.py"
    a.write_text(a.read_text().replace('"""Docstring."""', '"""Another, longer docstring."""\n\n')
                 .replace("# a comment", "# a different comment"))
    assert code_digest(["dgpkg.a"], package="dgpkg") == base
    (pkg / "d.py").write_text("VALUE = 2\n")
    assert code_digest(["dgpkg.a"], package="dgpkg") == base  # not imported by a
    (pkg / "sub" / "c.py").write_text("def g(x):\n    return 3 * x\n")
    edited = code_digest(["dgpkg.a"], package="dgpkg")
    assert edited != base
    (pkg / "sub" / "c.py").write_text("def g(x):\n    return 2 * x\n")
    assert code_digest(["dgpkg.a"], package="dgpkg") == base
    assert code_digest(["dgpkg.b"], package="dgpkg") != base


def test_code_digest_errors(pkg: Path) -> None:
    """A module outside the package, or a missing package, is a clear error."""
    with pytest.raises(InputError, match="'dgpkg.nope' is not a module of dgpkg"):
        code_digest(["dgpkg.nope"], package="dgpkg")
    with pytest.raises(InputError, match="package 'no_such_pkg_xyz' not found"):
        code_digest(["no_such_pkg_xyz.a"], package="no_such_pkg_xyz")
