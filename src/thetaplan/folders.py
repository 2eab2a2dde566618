"""Where thetaplan keeps files of its own between runs: the user's cache folder."""

from __future__ import annotations

import os
from pathlib import Path

CACHE_ENV = "THETAPLAN_CACHE"


def user_cache() -> Path:
    """``$THETAPLAN_CACHE``, else ``$XDG_CACHE_HOME/thetaplan``, else ``~/.cache/thetaplan`` (generated sites, the
    kernels compiled ahead of time when the package's folder is read-only)."""
    if os.environ.get(CACHE_ENV):
        return Path(os.environ[CACHE_ENV])
    return Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "thetaplan"
