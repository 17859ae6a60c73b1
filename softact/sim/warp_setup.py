"""Warp start-up for the simulator: quiet initialisation and the kernel cache location."""

from __future__ import annotations

import logging
import os

log = logging.getLogger(__name__)


def init_warp(quiet: bool = True) -> None:
    """Initialise Warp without printing its banner to stdout (so ``--json`` output stays clean).

    The kernel cache is Warp's default unless ``WARP_CACHE_PATH`` is set (CI sets it to
    ``.warp_cache`` in the repository so the ~90 s first compile happens once per run).
    """
    import warp as wp

    if quiet:
        wp.config.quiet = True
        wp.config.log_level = wp.LOG_WARNING
    wp.init()
    log.debug("warp %s, cache %s, devices %s", wp.__version__, os.environ.get("WARP_CACHE_PATH", "default"),
              [str(d) for d in wp.get_devices()])
