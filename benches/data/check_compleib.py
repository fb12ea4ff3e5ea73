"""Sanity-check benches/data/compleib.json (COMPleib plant models with n <= 10).

For every model: A must be n x n, B n x m, all entries finite. Prints max Re eig(A),
PBH stabilizability of (A, B) and the spectral radius of A.

PBH test: (A, B) is stabilizable iff rank [A - lambda I, B] = n for every eigenvalue
lambda of A with Re(lambda) >= 0. The rank is SVD-based: singular values above
1e-9 * (largest singular value) count. An eigenvalue counts as Re >= 0 if its real
part is >= -1e-9 * max(1, max|eig(A)|), so that exact zeros computed as -1e-17 are
not dropped.

Extra columns: "margin" is the smallest sigma_min/sigma_max of [A - lambda I, B] over
the tested eigenvalues (how close the PBH verdict is to the 1e-9 threshold; "-" if no
eigenvalue was tested); "time" is the model's time domain; for discrete-time models
"dt-stab" repeats the PBH test over eigenvalues with |lambda| >= 1 instead.

Usage: python benches/data/check_compleib.py
"""

import json
import pathlib
import sys

import numpy as np

RTOL = 1e-9


def pbh(A, B, unstable, rtol=RTOL):
    """(stabilizable, margin) of the PBH test over the eigenvalues selected by `unstable`."""
    n = A.shape[0]
    margin = None
    for lam in np.linalg.eigvals(A):
        if not unstable(lam):
            continue
        M = np.hstack([A - lam * np.eye(n), B.astype(complex)])
        s = np.linalg.svd(M, compute_uv=False)
        margin = s[-1] / s[0] if margin is None else min(margin, s[-1] / s[0])
    ok = margin is None or margin > rtol
    return ok, margin


def main():
    path = pathlib.Path(__file__).with_name("compleib.json")
    models = json.loads(path.read_text())
    names = [d["name"] for d in models]
    assert len(names) == len(set(names)), "duplicate model names"
    print(
        f"{'name':<6} {'n':>2} {'m':>2} {'max Re eig(A)':>14} {'stabilizable':>12} {'max |eig(A)|':>13}"
        f" {'margin':>9} {'time':>10} {'dt-stab':>7}"
    )
    n_bad = 0
    for d in models:
        A = np.array(d["A"], dtype=float)
        B = np.array(d["B"], dtype=float)
        n, m = d["n"], d["m"]
        assert A.shape == (n, n), (d["name"], A.shape)
        assert B.shape == (n, m), (d["name"], B.shape)
        assert np.all(np.isfinite(A)) and np.all(np.isfinite(B)), d["name"]
        for key in ("family", "source", "via"):
            assert isinstance(d.get(key), str) and d[key], (d["name"], key)
        eig = np.linalg.eigvals(A)
        rho = float(np.abs(eig).max())
        re_tol = RTOL * max(1.0, rho)
        stab, margin = pbh(A, B, lambda lam: lam.real >= -re_tol)
        n_bad += not stab
        dt = ""
        if d.get("time") == "discrete":
            dt = "yes" if pbh(A, B, lambda lam: abs(lam) >= 1 - re_tol)[0] else "NO"
        print(
            f"{d['name']:<6} {n:>2} {m:>2} {eig.real.max():>14.6g} {'yes' if stab else 'NO':>12} {rho:>13.6g}"
            f" {'-' if margin is None else f'{margin:.2e}':>9} {d.get('time', ''):>10} {dt:>7}"
        )
    print(f"{len(models)} models, {n_bad} not stabilizable by the continuous-time PBH test")
    return 0


if __name__ == "__main__":
    sys.exit(main())
