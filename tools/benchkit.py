"""Shared by the benchmarks in tools/: summary statistics and writing the result."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np


def stats_us(ns: list[int]) -> dict[str, float]:
    """Median, p99 and max in µs of durations in ns."""
    a = np.array(ns, dtype=float) / 1000.0
    return {"median": float(np.median(a)), "p99": float(np.percentile(a, 99)), "max": float(a.max())}


def emit(res: dict[str, Any], out: str) -> None:
    """Print the result as JSON and, when ``out`` is given, write it there too."""
    text = json.dumps(res, indent=2)
    print(text)
    if out:
        Path(out).write_text(text + "\n")
