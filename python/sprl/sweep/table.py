"""A study's table: reading and atomically writing ``runs.csv``, the per-point summary, fitted slopes."""

from __future__ import annotations

import csv
import math
import os
from pathlib import Path
from typing import Any

import numpy as np

from .study import Study, columns


def as_float(v: Any) -> float:
    try:
        return float(v)
    except (TypeError, ValueError):
        return math.nan


def summarize(study: Study, rows: list[dict]) -> list[dict]:
    """Mean, standard deviation and count of the numeric columns per grid point, over seeds."""
    group_axes = [a for a in study.axes if a != "seed"]
    numeric = [
        c
        for c in columns(study)
        if c.startswith(("error_K", "estimate_", "seconds_"))
        or c.endswith(("state_error", "control_error", "terminal_error", "cost_gap"))
    ]
    groups: dict = {}
    for r in rows:
        groups.setdefault(tuple(str(r.get(a)) for a in group_axes), []).append(r)
    out = []
    for key, members in groups.items():
        entry = dict(zip(group_axes, key))
        entry["runs"] = len(members)
        entry["failed"] = sum(1 for r in members if r.get("error_type"))
        for c in numeric:
            vals = np.array([as_float(r.get(c)) for r in members])
            vals = vals[np.isfinite(vals)]
            entry[f"{c}_mean"] = float(vals.mean()) if vals.size else math.nan
            entry[f"{c}_std"] = float(vals.std(ddof=1)) if vals.size > 1 else math.nan
        out.append(entry)
    return out


def write_csv(path: Path, rows: list[dict], cols: list[str] | None = None) -> None:
    cols = cols or (list(rows[0]) if rows else [])
    tmp = path.with_name(f".{path.name}.tmp")
    with tmp.open("w", newline="", encoding="utf-8") as f:
        w = csv.DictWriter(f, fieldnames=cols, extrasaction="ignore")
        w.writeheader()
        w.writerows(rows)
    os.replace(tmp, path)


def slope_with_interval(x: np.ndarray, y: np.ndarray) -> tuple[float, float]:
    """The least-squares slope of log y on log x and the half-width of its 95 % interval."""
    lx, ly = np.log(x), np.log(y)
    if lx.size < 3 or np.ptp(lx) == 0:
        return (float(np.polyfit(lx, ly, 1)[0]) if lx.size >= 2 and np.ptp(lx) > 0 else math.nan), math.nan
    coef, cov = np.polyfit(lx, ly, 1, cov=True)
    from scipy.stats import t as student_t

    return float(coef[0]), float(student_t.ppf(0.975, lx.size - 2) * math.sqrt(cov[0, 0]))
