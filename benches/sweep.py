"""Throughput of `sprl.sweep` on Dask against a plain in-process loop, side by side in one run.

Two task sizes, both on the paper example: "small" (model-based only, one composite: a few ms per run)
and "large" (T = 100, learning both regulators with the automatic window, and two composites for the
learned and the model gains: about 100 ms).
For each: the in-process loop (`inline=True`), a LocalCluster of 1 and of 2 single-threaded worker
processes with one run per Dask task (`chunk=1`) and with the automatic chunking, after the cluster
has started (its start-up is reported apart).

Usage: python benches/sweep.py [--runs N]
"""

import argparse
import time

from dask.distributed import Client

import sprl
from sprl.reproduction import PAPER_DATA
from sprl.sweep import Study, local_cluster


def study(kind: str, runs: int) -> Study:
    seeds = tuple(range(runs))
    if kind == "small":
        return Study(PAPER_DATA, {"seed": seeds}, forms=("feedback",), learning=False)
    data = {**PAPER_DATA, "horizon": 100.0}
    return Study(data, {"seed": seeds}, forms=("feedback", "replanned"), learning=True)


def timed(fn):
    t0 = time.perf_counter()
    fn()
    return time.perf_counter() - t0


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", type=int, default=200)
    args = ap.parse_args()
    clients = {}
    for n in (1, 2):
        t0 = time.perf_counter()
        clients[n] = Client(local_cluster(n))
        print(f"LocalCluster of {n} worker(s) started in {time.perf_counter() - t0:.2f} s")
    for kind, runs in (("small", args.runs), ("large", max(40, args.runs // 5))):
        st = study(kind, runs)
        sprl.sweep(st, inline=True)  # warm the caches
        base = timed(lambda: sprl.sweep(st, inline=True))
        print(f"\n{kind}: {runs} runs, in-process loop {base:.2f} s ({base / runs * 1e3:.1f} ms per run)")
        for n, client in clients.items():
            for chunk in (1, None):
                sprl.sweep(st, client=client, chunk=chunk)  # the workers import sprl once
                t = timed(lambda: sprl.sweep(st, client=client, chunk=chunk))
                over = (t * n - base) / runs * 1e3
                print(
                    f"  {n} worker(s), {'1 run per task' if chunk else 'auto chunks   '}: {t:.2f} s, "
                    f"throughput {base / t:.2f}x the loop, overhead {over:+.2f} ms per run "
                    f"({(t * n - base) / base:+.0%} of the work)"
                )
    for client in clients.values():
        cluster = client.cluster
        client.close()
        cluster.close()


if __name__ == "__main__":
    main()
