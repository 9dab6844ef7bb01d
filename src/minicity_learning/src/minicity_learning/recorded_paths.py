"""Paths as results and model metadata record them: never one machine's absolute path.

A file inside the checkout (``$MINICITY_ROOT``, set by env.sh, else the working directory) is
recorded relative to it (``data/table2/dataset``); anything else by its name only.
"""
from __future__ import annotations

import os
from pathlib import Path


def recorded_path(path) -> str:
    """``path`` relative to the repository if it lies inside it, else just its file name."""
    root = Path(os.environ.get("MINICITY_ROOT") or Path.cwd()).resolve()
    full = Path(path).resolve()
    try:
        return full.relative_to(root).as_posix()
    except ValueError:
        return full.name
