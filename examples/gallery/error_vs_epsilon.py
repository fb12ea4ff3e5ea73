"""Error against ε, with seed bands.

A study (`sprl.sweep`, here in this process) over ε and exploration seeds on the paper example: the
composites' largest state error against the exact optimum, mean and ±1 standard deviation over seeds,
with fitted log-log slopes and 95 % intervals (Theorem 2.1: O(ε)).
"""

import os
from pathlib import Path

import numpy as np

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
    print(f"epsilon = {float(row['epsilon']):.3g}: learned feedback composite error "
          f"{row['learned_feedback_state_error_mean']:.2e} ± {row['learned_feedback_state_error_std']:.1e}")
