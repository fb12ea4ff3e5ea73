"""Peak memory of exploration and learning against the episode's budget estimate.

Each size runs in its own process: the paper example explored for ``rows`` intervals of 1 ms, then the
initial regulator learned on the whole episode (a fixed window, ``max_error = inf``). Peak resident memory
(``ru_maxrss``) is reported above the interpreter's own, after exploring and after learning, beside the
core's estimate for the episode's rows and their half-step twin (what ``explore`` checks against its
4 GiB budget).

``--recorded SAMPLES ...``: a record instead, an oscillator sampled at 1 kHz with 0.1 % noise (exact
discretization, a 20-sine input): the peak after ``rows_from_samples`` (the default interval of two samples,
instrumental variables) and after ``learn_from_recorded`` on it, against the samples' own size; with
``--both``, after ``learn_regulators_from_recorded`` (both regulators, the terminal one on the record's
last half read backwards) instead.

Run:  python benches/memory.py [ROWS ...]     (default 200000 1000000)
      python benches/memory.py --recorded [--both] [SAMPLES ...]     (default 1000000)
"""

from __future__ import annotations

import subprocess
import sys

CHILD = """
import resource, sys, sprl
rows = int(sys.argv[1])
T = rows * 1e-3
p = sprl.paper_example(horizon=max(2.5 * T, 10.0))
o = sprl.LearningOptions(interval=1e-3, window=T, max_error=float("inf"))
rss = lambda: resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1e3
base = rss()
ep = sprl.explore(p, o, t1=T)
explored = rss()
A, B, Q, R = p.at(0.0)
sprl.learn_regulator(ep, Q=Q, R=R, options=o)
learned = rss()
estimate = 2 * rows * (4 + 3 + 4 + 4 + 1) * 8 / 1e6  # n = m = 1: the core's rows_bytes, twin included
print(f"rows {rows:>8}: explore +{explored - base:6.0f} MB (estimate {estimate:5.0f} MB), "
      f"explore + learn +{learned - base:6.0f} MB")
"""


RECORDED = """
import resource, sys, numpy as np, scipy.linalg, sprl
k, both = int(sys.argv[1]), sys.argv[2] == "both"
rss = lambda: resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1e3
rng = np.random.default_rng(0)
t = np.arange(k) * 1e-3
A, B = np.array([[0.0, 1.0], [-1.0, -0.2]]), np.array([[0.0], [1.0]])
u = np.zeros((k, 1))
for f, ph in zip(rng.uniform(0, 20, 20), rng.uniform(0, 6, 20)):
    u[:, 0] += np.sin(f * t + ph)
Ad = scipy.linalg.expm(A * 1e-3)
Bd = np.linalg.solve(A, Ad - np.eye(2)) @ B
x = np.zeros((k, 2))
x[0] = 1.0
for i in range(k - 1):
    x[i + 1] = Ad @ x[i] + Bd @ u[i]
x += 1e-3 * x.std() * rng.normal(size=x.shape)
size = (t.nbytes + x.nbytes + u.nbytes) / 1e6
base = rss()
ep = sprl.rows_from_samples(t, x, u)
rows, n_rows, estimator = rss(), ep.rows, ep.estimator
del ep  # the learner makes its own
learn = sprl.learn_regulators_from_recorded if both else sprl.learn_from_recorded
learn(t, x, u, Q=np.eye(2), R=np.eye(1), options=sprl.LearningOptions(max_error=float("inf")))
learned = rss()
print(f"samples {k:>8} ({size:.0f} MB, {n_rows} rows, {estimator}): rows_from_samples +{rows - base:.0f} MB "
      f"({(rows - base) / size:.1f}x), {learn.__name__} +{learned - base:.0f} MB ({(learned - base) / size:.1f}x)")
"""


def main() -> None:
    args = sys.argv[1:]
    recorded, both = "--recorded" in args, "--both" in args
    args = [a for a in args if a not in ("--recorded", "--both")]
    sizes = [int(a) for a in args] or ([1_000_000] if recorded else [200_000, 1_000_000])
    for rows in sizes:
        child = RECORDED if recorded else CHILD
        out = subprocess.run(
            [sys.executable, "-c", child, str(rows), "both" if both else "one"], capture_output=True, text=True
        )
        print(out.stdout.strip() or out.stderr.strip()[-300:], flush=True)


if __name__ == "__main__":
    main()
