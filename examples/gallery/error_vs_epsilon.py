"""Error against ε, with seed bands.

A study (`sprl.sweep`, here in this process) over ε and exploration seeds on the paper example. First
figure: the composites' largest state error against the exact optimum, mean and ±1 standard deviation
over seeds, with fitted log-log slopes and 95 % intervals (Theorem 2.1: O(ε)); the bands are thinner
than the markers, because every seed learns the gains to about 1e-9 and the O(ε) of the composite
dominates. Second figure: where the seeds do differ, the learned gains' true relative error (min–max
band over seeds, median line) and each run's error estimate against its true error (above the diagonal:
the estimate covers the truth).
"""

import os
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

import sprl
from sprl.reproduction import PAPER_DATA

OUT = Path(os.environ.get("SPRL_GALLERY_OUT", "."))
quick = bool(os.environ.get("SPRL_DOCS_QUICK"))
eps = tuple(np.geomspace(0.9, 0.02, 4 if quick else 8))
seeds = (0, 1) if quick else (0, 1, 2, 3)
study = sprl.Study(PAPER_DATA, {"epsilon": eps, "seed": seeds}, forms=("feedback", "replanned"))
res = sprl.sweep(study, inline=True, out=OUT / "study")
os.replace(res.files["error_vs_epsilon"], OUT / "error_vs_epsilon.png")
print(f"{len(res.rows)} runs in {res.seconds:.1f} s, {sum(bool(r['error_type']) for r in res.rows)} failed")
for row in res.summary:
    print(
        f"epsilon = {float(row['epsilon']):.3g}: learned feedback composite error "
        f"{row['learned_feedback_state_error_mean']:.2e} ± {row['learned_feedback_state_error_std']:.1e}"
    )

runs = [r for r in res.rows if not r["error_type"]]
fig = Figure(figsize=(11, 4.2), layout="constrained")
left, right = fig.subplots(1, 2)
for gain, color in (("Ka", "tab:blue"), ("Kb", "tab:red")):
    by_eps = {}
    for r in runs:
        by_eps.setdefault(float(r["epsilon"]), []).append((r[f"error_{gain}"], r[f"estimate_{gain}"]))
    e = np.array(sorted(by_eps))
    err = [np.array([v[0] for v in by_eps[k]]) for k in e]
    est = [np.array([v[1] for v in by_eps[k]]) for k in e]
    left.fill_between(e, [v.min() for v in err], [v.max() for v in err], color=color, alpha=0.2)
    left.plot(e, [np.median(v) for v in err], "o-", color=color, label=f"true error of {gain} (median, min–max)")
    left.plot(e, [np.median(v) for v in est], "s--", color=color, alpha=0.7, label=f"estimate of {gain} (median)")
    t = np.array([r[f"error_{gain}"] for r in runs])
    s = np.array([r[f"estimate_{gain}"] for r in runs])
    right.loglog(t, s, "o", color=color, alpha=0.7, label=gain)
    print(
        f"{gain}: {len(t)} runs, true error {t.min():.1e} to {t.max():.1e}, "
        f"estimate / true error {np.min(s / t):.1f} to {np.max(s / t):.0f}, covered {int(np.sum(s >= t))}/{len(t)}"
    )
left.set(
    xscale="log",
    yscale="log",
    xlabel="ε = 1/T",
    ylabel="max|K̂ − K| / max|K|",
    title=f"learned gains over {len(seeds)} seeds",
)
left.legend(fontsize=8)
lo, hi = right.get_xlim()[0], right.get_ylim()[1]
right.plot([lo, hi], [lo, hi], "k:", label="estimate = true error")
right.set(xlabel="true relative error", ylabel="error estimate", title="every run: estimate against truth")
right.legend(fontsize=8)
for ax in (left, right):
    ax.grid(True, which="both", alpha=0.3)
fig.savefig(OUT / "gain_error_vs_epsilon.png", dpi=110)
