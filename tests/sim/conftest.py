"""Fixtures of the simulator tests: the Warp kernel cache location."""

from __future__ import annotations

import os

os.environ.setdefault("WARP_CACHE_PATH", os.path.join(os.path.dirname(__file__), "..", "..", ".warp_cache"))
