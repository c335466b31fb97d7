"""Helpers the benchmark scripts share (imported as ``benchutil``: scripts/ is on sys.path when one runs)."""

from __future__ import annotations

import os


def pin_to_one_core() -> str:
    """Pin this process to one CPU (the first allowed); returns a note for the report."""
    if not hasattr(os, "sched_setaffinity"):
        return "not pinned (no sched_setaffinity)"
    cpu = min(os.sched_getaffinity(0))
    os.sched_setaffinity(0, {cpu})
    return f"pinned to CPU {cpu}"
