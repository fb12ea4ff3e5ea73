"""A study's figures: the composites' errors against ε and the ``plot`` axes."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..plotting import new_figure
from .study import PROBLEM_AXES, Study, columns
from .table import as_float, slope_with_interval


def spread_label(study: Study, name: str) -> str:
    """What the band around each point spans: the other axes that vary at one value of ``name``."""
    over = [("seeds" if a == "seed" else a) for a, values in study.axes.items() if a != name and len(values) > 1]
    return f"mean ± 1 sd over {', '.join(over)}" if over else "one run per point"


def draw_figures(study: Study, rows: list[dict], out: Path) -> dict:
    files = {}
    kinds = [c for c in columns(study) if c.endswith("_state_error")]
    axis = "epsilon" if "epsilon" in study.axes else ("horizon" if "horizon" in study.axes else None)
    for name in ([axis] if axis else []) + [a for a in study.plot if a != axis]:
        fig, axes = new_figure(size=(6.4, 4.6))
        ax = axes[0][0]
        for kind in kinds:
            pts: dict = {}
            for r in rows:
                v, y = as_float(r.get(name)), as_float(r.get(kind))
                if name == "horizon":
                    v = 1.0 / v
                if np.isfinite(v) and np.isfinite(y) and y > 0 and v > 0:
                    pts.setdefault(v, []).append(y)
            if not pts:
                continue
            xs = np.array(sorted(pts))
            mean = np.array([np.mean(pts[x]) for x in xs])
            std = np.array([np.std(pts[x]) for x in xs])
            label = kind.removesuffix("_state_error").replace("_", " ")
            if name in PROBLEM_AXES:
                allx = np.concatenate([[x] * len(pts[x]) for x in xs])
                ally = np.concatenate([pts[x] for x in xs])
                s, ci = slope_with_interval(allx, ally)
                label += f" (slope {s:.2f} ± {ci:.2f})" if np.isfinite(ci) else f" (slope {s:.2f})"
            (line,) = ax.plot(xs, mean, "o-", label=label)
            ax.fill_between(xs, np.maximum(mean - std, mean * 1e-3), mean + std, color=line.get_color(), alpha=0.2)
        xlabel = "ε = 1/T" if name in PROBLEM_AXES else name
        ax.set_xscale("log" if name in PROBLEM_AXES or name in ("measurement_noise", "amplitude") else "linear")
        ax.set_yscale("log")
        ax.set_xlabel(xlabel)
        ax.set_ylabel(f"max |x(t) − x*(t)| ({spread_label(study, name)})")
        ax.grid(alpha=0.3, which="both")
        if ax.lines:
            ax.legend(fontsize=8)
        fig.tight_layout()
        fname = out / f"error_vs_{'epsilon' if name in PROBLEM_AXES else name}.png"
        fig.savefig(fname, dpi=110)
        files[f"error_vs_{name}"] = str(fname)
    return files
