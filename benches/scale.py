"""Learning at scale: time, peak memory and accuracy against the state dimension n (issue 24).

Each case runs in its own process (peak memory is ``ru_maxrss`` above the interpreter's): a random stable
time-invariant plant with m = n // 4 + 1 inputs (``benches/compare.py``'s ``lti_problem``), learned two ways,
both regulators, error estimates on:

* ``defaults``: ``learn_regulators`` at the default options on a horizon of 200 (windows chosen
  automatically, both drift models, both estimators): what a user gets;
* ``fixed``: the cheapest path, one frozen-model window of 7 rows per unknown (``drift=False``, amplitude
  1, ``rank_rtol = 1e-9``), the initial regulator only.

Accuracy is ``max|K - K*|/max|K*|`` against ``scipy.linalg.solve_continuous_are``, with the estimate beside
it (the plant is time-invariant, so the learned gain must equal the ARE gain). The cost exponent is the
least-squares slope of log(time) against log(n) over the sizes run.

    python benches/scale.py                       # n = 5, 10, 20 on both paths
    python benches/scale.py --n 5 10 20 50 --path fixed --plot benches/results/scale.png
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys

import numpy as np

CHILD = r"""
import json, resource, sys, time
import numpy as np
from scipy.linalg import solve_continuous_are, solve_continuous_lyapunov
import sprl
n, path = int(sys.argv[1]), sys.argv[2]
m = n // 4 + 1
rng = np.random.default_rng(100 + n)
A = rng.normal(size=(n, n)) / np.sqrt(n) - 1.5 * np.eye(n)
B = rng.normal(size=(n, m))
Q, R = np.eye(n), np.eye(m)
def are_gain(a, b):
    # scipy's root, polished by three Newton (Kleinman) steps: for the reversed pair at n = 30 scipy's own
    # residual was 7e-6 and its gain 6e-11 off the polished one, above the learned gain's error.
    P = solve_continuous_are(a, b, Q, R)
    for _ in range(3):
        K = np.linalg.solve(R, b.T @ P)
        F = a - b @ K
        P = solve_continuous_lyapunov(F.T, -(Q + K.T @ R @ K))
        P = (P + P.T) / 2
    return np.linalg.solve(R, b.T @ P)
K_true = are_gain(A, B)
rss = lambda: resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1e3
base = rss()
t0 = time.perf_counter()
if path == "defaults":
    p = sprl.Problem.create(A, B, Q, R, horizon=200.0, x0=np.ones(n), xT=np.zeros(n))
    res = sprl.learn_regulators(p)
    # The terminal regulator of a time-invariant plant is the reversed problem's: the ARE of (-A, -B).
    K_b = are_gain(-A, -B)
    regs = [(res.regulator("initial"), K_true), (res.regulator("terminal"), K_b)]
else:
    p = sprl.Problem.create(A, B, Q, R, horizon=1000.0, x0=np.ones(n), xT=np.zeros(n))
    u = n * (n + 1) // 2 + n * m
    o = sprl.LearningOptions(amplitude=1.0, rank_rtol=1e-9, window=7 * u * 0.01, drift=False)
    ep = sprl.explore(p, o, t1=o.window)
    regs = [(sprl.learn_regulator(ep, Q=Q, R=R, options=o), K_true)]
seconds = time.perf_counter() - t0
out = dict(n=n, m=m, path=path, seconds=seconds, peak_mb=rss() - base, sides=[])
for reg, K in regs:
    err = float(np.abs(reg.K - K).max() / np.abs(K).max())
    out["sides"].append(dict(error=err, estimate=float(reg.error_estimate.total), rows=int(reg.rows),
                             gain=reg.gain, covered=bool(err <= reg.error_estimate.total)))
print(json.dumps(out))
"""


def run(n: int, path: str) -> dict:
    proc = subprocess.run([sys.executable, "-c", CHILD, str(n), path], capture_output=True, text=True)
    if proc.returncode != 0:
        return dict(n=n, path=path, failed=proc.stderr.strip().splitlines()[-1])
    return json.loads(proc.stdout)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, nargs="+", default=[5, 10, 20])
    ap.add_argument("--path", choices=["defaults", "fixed", "both"], default="both")
    ap.add_argument("--plot", help="write a figure of time against n here (png)")
    args = ap.parse_args(argv)
    paths = ["fixed", "defaults"] if args.path == "both" else [args.path]
    results = {}
    for path in paths:
        print(f"## {path}")
        rows = []
        for n in args.n:
            r = run(n, path)
            if "failed" in r:
                print(f"  n = {n:3d}: failed: {r['failed']}", flush=True)
                continue
            sides = "; ".join(
                f"{s['rows']} rows {s['gain']} error {s['error']:.1e} estimate {s['estimate']:.1e}"
                + ("" if s["covered"] else " MISS")
                for s in r["sides"]
            )
            print(f"  n = {n:3d}, m = {r['m']:2d}: {r['seconds']:7.2f} s, +{r['peak_mb']:6.0f} MB; {sides}", flush=True)
            rows.append(r)
        if len(rows) >= 2:
            slope = np.polyfit(np.log([r["n"] for r in rows]), np.log([r["seconds"] for r in rows]), 1)[0]
            print(f"  fitted cost exponent in n: {slope:.2f}")
        results[path] = rows
    if args.plot:
        from matplotlib.figure import Figure

        fig = Figure(figsize=(5, 3.5))
        ax = fig.subplots()
        for path, rows in results.items():
            ax.loglog([r["n"] for r in rows], [r["seconds"] for r in rows], "o-", label=path)
        ax.set_xlabel("states n (m = n // 4 + 1)")
        ax.set_ylabel("learning time, s")
        ax.legend()
        ax.grid(True, which="both", alpha=0.3)
        fig.tight_layout()
        fig.savefig(args.plot, dpi=120)
        print(f"wrote {args.plot}")


if __name__ == "__main__":
    main()
