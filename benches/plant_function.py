"""Cost of a black-box plant: a Python f(t, x, u) called back from the Rust RK4,
against the same linear plant in the core, side by side in one run.

Usage: python benches/plant_function.py
"""

import time

import numpy as np

import sprl

A = np.array([[0.0, 1.0], [-1.0, -0.4]])
B = np.array([[0.0], [1.0]])


def f(t, x, u):
    return A @ x + B @ u


def best(fn, repeat=5):
    out = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        out = min(out, time.perf_counter() - t0)
    return out


def main():
    opts = sprl.LearningOptions()
    span = 10.0
    plants = {"function": sprl.Plant.from_function(f, states=2, inputs=1), "linear": sprl.Plant.from_matrices(A, B)}
    times = {k: best(lambda p=p: sprl.explore(p, opts, t1=span, x0=[1.0, 0.0])) for k, p in plants.items()}
    steps = span / opts.interval * opts.substeps
    calls = steps * 4 * 3  # four stages; the episode and its half-step twin (twice the steps)
    bare = best(lambda: [f(0.0, np.zeros(2), np.zeros(1)) for _ in range(10000)]) / 10000
    print(
        f"{span:g} s of exploration, {steps:.0f} RK4 steps: function plant {times['function'] * 1e3:.1f} ms, "
        f"linear plant {times['linear'] * 1e3:.2f} ms ({times['function'] / times['linear']:.0f}x)"
    )
    print(f"per call of f: {times['function'] / calls * 1e6:.2f} us, of which f itself {bare * 1e6:.2f} us")


if __name__ == "__main__":
    main()
