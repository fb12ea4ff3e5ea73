"""Peak memory of exploration and learning against the episode's budget estimate.

Each size runs in its own process: the paper example explored for ``rows`` intervals of 1 ms, then the
initial regulator learned on the whole episode (a fixed window, ``max_error = inf``). Peak resident memory
(``ru_maxrss``) is reported above the interpreter's own, after exploring and after learning, beside the
core's estimate for the episode's rows and their half-step twin (what ``explore`` checks against its
4 GiB budget).

Run:  python benches/memory.py [ROWS ...]     (default 200000 1000000)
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


def main() -> None:
    sizes = [int(a) for a in sys.argv[1:]] or [200_000, 1_000_000]
    for rows in sizes:
        out = subprocess.run([sys.executable, "-c", CHILD, str(rows)], capture_output=True, text=True)
        print(out.stdout.strip() or out.stderr.strip()[-300:], flush=True)


if __name__ == "__main__":
    main()
