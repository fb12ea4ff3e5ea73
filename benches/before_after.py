"""Before/after timings of a change, measured side by side in one run.

Runs the same snippets alternately in two Python environments (e.g. the
previous release built into its own venv, and this tree), so that machine
noise hits both alike. For issue 10 (the typed seam):

* the composite forms on the paper example at eps = 0.1, timed in-process
  (best of 300 calls each);
* ``sprl solve examples/spring.toml`` (2 states, T = 20) as a whole command,
  with the default BLAS threads and with OPENBLAS_NUM_THREADS=1.

Run:  python benches/before_after.py --before /path/to/old/venv/bin/python
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

COMPOSITE = r"""
import json, time, sprl
p = sprl.paper_example(epsilon=0.1)
g = sprl.CompositeGains.from_regulators(sprl.initial_regulator(p), sprl.terminal_regulator(p))
out = {}
for form in ("feedback", "additive", "replanned"):
    best = float("inf")
    for _ in range(REPEAT):
        t0 = time.perf_counter(); r = sprl.simulate_composite(p, g, form=form); best = min(best, time.perf_counter() - t0)
    out[form] = (best, r.terminal_error)
for label, make in (("learn_regulators paper eps=0.1", lambda: sprl.paper_example(epsilon=0.1)),
                    ("learn_regulators spring", lambda: sprl.Problem.create("[[0, 1], [-(1 + 0.5*tau), -0.2]]", [[0.0], [1.0]],
                                                                            [[1.0, 0.0], [0.0, 1.0]], [[1.0]], horizon=20.0,
                                                                            x0=[1, 0], xT=[0, 0]))):
    prob = make()
    best = float("inf")
    for _ in range(max(3, REPEAT // 30)):
        t0 = time.perf_counter(); sprl.learn_regulators(prob); best = min(best, time.perf_counter() - t0)
    out[label] = (best, None)
print(json.dumps(out))
"""


def composite(python: str, repeat: int) -> dict:
    code = COMPOSITE.replace("REPEAT", str(repeat))
    return json.loads(
        subprocess.run([python, "-c", code], capture_output=True, text=True, check=True, cwd="/tmp").stdout
    )


def solve(python: str, threads: str | None) -> float:
    env = dict(os.environ)
    env.pop("OPENBLAS_NUM_THREADS", None)
    if threads:
        env["OPENBLAS_NUM_THREADS"] = threads
    t0 = time.perf_counter()
    subprocess.run(
        [python, "-m", "sprl", "solve", str(ROOT / "examples" / "spring.toml"), "--quiet"],
        capture_output=True,
        check=True,
        env=env,
        cwd="/tmp",
    )
    return time.perf_counter() - t0


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--before", required=True, help="python of the environment with the previous version")
    ap.add_argument("--after", default=sys.executable, help="python of this version (default: this one)")
    ap.add_argument("--rounds", type=int, default=3)
    args = ap.parse_args(argv)
    envs = {"before": args.before, "after": args.after}
    best = {}
    for _ in range(args.rounds):
        for name, py in envs.items():  # alternate, so both see the same machine
            c = composite(py, 300)
            for form, (t, miss) in c.items():
                key = (name, form if form.startswith("learn") else f"composite {form}")
                best[key] = min(best.get(key, (float("inf"), miss))[0], t), miss
            for threads in (None, "1"):
                key = (name, f"sprl solve spring.toml, OPENBLAS_NUM_THREADS={threads or 'default'}")
                best[key] = min(best.get(key, (float("inf"), None))[0], solve(py, threads)), None
    labels = sorted({k[1] for k in best})
    print(f"{'case':58s} {'before':>12s} {'after':>12s} {'ratio':>8s}")
    for label in labels:
        b, a = best[("before", label)][0], best[("after", label)][0]
        unit, scale = ("ms", 1e3) if b < 1 else ("s", 1.0)
        print(f"{label:58s} {b * scale:10.3f}{unit:>2s} {a * scale:10.3f}{unit:>2s} {b / a:7.1f}x")
    for name in envs:
        fb = best[(name, "composite feedback")][0]
        rp = best[(name, "composite replanned")][0]
        print(
            f"{name}: replanned / feedback = {rp / fb:.2f}  (terminal miss {best[(name, 'composite replanned')][1]:.2e})"
        )


if __name__ == "__main__":
    main()
