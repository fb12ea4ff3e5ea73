"""Learn rate on a collection of published plant models (COMPleib, n <= 10, or CAREX).

For every continuous-time, stabilizable model of ``benches/data/compleib.json``:
the behaviour gain ``K_e = lqr(A, B, I, I)`` (stabilizing),
and the initial regulator learned at the default options from 100 s of
exploration under ``u = -K_e x + e(t)`` from ``x0 = 1``. The truth is the ARE gain of ``(A, B, I, I)``.
Each model ends in one of: learned to 1e-5 (``ok``), learned less accurately
but within the error estimate (``loose``), refused with a typed error
(``refused``), or a gain outside its error estimate (``WRONG``, must be 0).
The plant is a :class:`sprl.Plant` (no fixed-endpoint problem), so models
whose reversed pair ``(-A, -B)`` is not stabilizable run too.

``--set carex`` runs the continuous-time CAREX examples of ``benches/data/carex.json``
(Benner, Laub, Mehrmann 1995, the cases of scipy's ``test_solve_continuous_are``) instead,
each with its own weights ``Q, R`` (in the behaviour gain, the learning and the truth).
A case is skipped, with the reason, if ``(A, B)`` is not stabilizable, ``(A, Q)`` not
detectable (PBH on ``[A - lambda I; Q]``), or ``sprl.lqr`` refuses it. Models with ``n > --max-n`` (default 10, so all of COMPleib's) are skipped: the
regression has ``n(n+1)/2 + nm`` unknowns (CAREX 15, n = 39 and m = 20, had not finished after 20 min).

``--set published`` runs the field's standard examples of ``benches/data/published.json`` with their own
weights: Jiang & Jiang's (2012) 6-state, 2-input engine and Bian & Jiang's (2016) power system (each entry
names its source and how its numbers were obtained).

``--set controlgym`` runs the continuous-time linear models of the ``controlgym`` package (Zhang et al.,
"Controlgym: large-scale control environments for benchmarking reinforcement learning algorithms", 2024;
37 models, n = 2 ... 480, most of them COMPleib's plants) with controlgym's own weights: ``Q = C1'C1``,
``R = D12'D12`` (``max eig(D12'D12) I`` for ac1, ac6 and ac8, as controlgym does) and the cross weight
``N = C1'D12``. The cross weight is removed by the pre-feedback ``u = v - R^-1 N' x``, which needs only the
weights, not the plant: the learning sees ``(A - B R^-1 N', B)`` with ``Q - N R^-1 N'``, and the learned
gain is ``K_v + R^-1 N'``, compared with ``sprl.lqr(A, B, Q, R, N)``. The bench reads the package's
``.mat`` files and never imports it (controlgym pins numpy < 2 and needs torch):
``pip install --no-deps controlgym`` is enough.

Usage: python benches/learn_rate.py [--set {compleib,carex,published,controlgym}] [--only NAME ...] [--max-n N]
       [--json out.json]
"""

import argparse
import json
import pathlib
import time

import numpy as np

import sprl


def stabilizable(A, B, rtol=1e-9):
    n = A.shape[0]
    for lam in np.linalg.eigvals(A):
        if lam.real >= -rtol * max(1.0, np.abs(np.linalg.eigvals(A)).max()):
            s = np.linalg.svd(np.hstack([A - lam * np.eye(n), B.astype(complex)]), compute_uv=False)
            if s[-1] <= rtol * s[0]:
                return False
    return True


def controlgym_models():
    """controlgym's linear models with its weights, from the installed package's files (never imported)."""
    import importlib.util

    import scipy.io

    spec = importlib.util.find_spec("controlgym")
    if spec is None:
        raise SystemExit("--set controlgym needs the package's files: pip install --no-deps controlgym")
    folder = pathlib.Path(spec.submodule_search_locations[0], "envs", "linear_control_src")
    models = []
    for path in sorted(folder.glob("*.mat")):
        d = scipy.io.loadmat(path)
        A, B, C1, D12 = (np.asarray(d[k], float) for k in ("A", "B2", "C1", "D12"))
        R = D12.T @ D12
        if path.stem in ("ac1", "ac6", "ac8"):  # controlgym's own exception
            R = np.linalg.eigvalsh(R).max() * np.eye(R.shape[0])
        n, m = B.shape
        models.append(dict(name=path.stem, n=n, m=m, A=A, B=B, Q=C1.T @ C1, R=R, N=C1.T @ D12))
    return models


def without_cross_weight(model):
    """``(A - B R^-1 N', B, Q - N R^-1 N', R)`` and ``R^-1 N'``: the problem the pre-feedback
    ``u = v - R^-1 N' x`` leaves (no cross weight), and the gain it adds back."""
    A, B, Q, R = (np.array(model[k], float) for k in "ABQR")
    N = np.array(model.get("N", np.zeros(B.shape)), float)
    shift = np.linalg.solve(R, N.T)
    Qv = Q - N @ shift
    return A - B @ shift, B, 0.5 * (Qv + Qv.T), R, shift


def skip_reason(model):
    """Why a CAREX, published or controlgym case cannot run (None if it can): the ARE's assumptions
    (after removing a cross weight), or sprl.lqr's refusal."""
    R = np.array(model["R"], float)
    if np.linalg.eigvalsh(0.5 * (R + R.T)).min() <= 1e-12 * max(1.0, np.abs(R).max()):
        return "R is singular (no LQR)"
    A, B, Q, R, _ = without_cross_weight(model)
    if not stabilizable(A, B):
        return "(A, B) not stabilizable"
    # PBH: rank [A - lambda I; Q] = n (ker Q = ker Q^(1/2) for Q >= 0); a positive definite Q is detectable
    # (the relative rank test would call CAREX 12's Q = U diag(1e-6, 1, 1e6) U' beside a ||A|| = 2e6 undetectable)
    if np.linalg.eigvalsh(0.5 * (Q + Q.T)).min() <= 0 and not stabilizable(A.T, Q):
        return "(A, Q) not detectable"
    try:
        sprl.lqr(A, B, Q, R)
    except sprl.SprlError as exc:
        return f"lqr: {type(exc).__name__}: {str(exc)[:160]}"
    return None


def run(model, options):
    n, m = np.shape(model["B"])
    model = {"Q": np.eye(n), "R": np.eye(m), **model}
    A, B, Q, R, shift = without_cross_weight(model)
    # The truth with the cross weight, where there is one: an independent check of the change of variables.
    K_true = sprl.lqr(*(np.array(model[k], float) for k in "ABQR"), N=model.get("N"))[0]
    K = sprl.lqr(A, B, Q, R)[0]
    p = sprl.Plant.from_matrices(A, B)  # the initial regulator only: no fixed-endpoint problem needed
    opts = sprl.LearningOptions(exploration_gain=K, **options)
    t0 = time.perf_counter()
    try:
        ep = sprl.explore(p, opts, t1=100.0, x0=np.ones(n))
        reg = sprl.learn_regulator(ep, Q=Q, R=R, options=opts)
    except sprl.SprlError as exc:
        return dict(
            outcome="refused", error=f"{type(exc).__name__}: {str(exc)[:160]}", seconds=time.perf_counter() - t0
        )
    err = float(np.abs(reg.K + shift - K_true).max() / np.abs(K_true).max())
    est = float(reg.error_estimate.total)
    outcome = "WRONG" if err > est else ("ok" if err <= 1e-5 else "loose")
    return dict(
        outcome=outcome,
        error=err,
        estimate=est,
        window=reg.window,
        drift=reg.drift,
        integrator=ep.integrator,
        seconds=time.perf_counter() - t0,
    )


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--set", choices=("compleib", "carex", "published", "controlgym"), default="compleib")
    ap.add_argument("--only", nargs="*")
    ap.add_argument("--json")
    ap.add_argument("--probe", default="uniform")
    ap.add_argument("--max-n", type=int, default=10, help="skip larger models (CAREX n = 39: over 20 min each)")
    args = ap.parse_args()
    if args.set == "controlgym":
        models = controlgym_models()
    else:
        models = json.loads(pathlib.Path(__file__).with_name("data").joinpath(f"{args.set}.json").read_text())
    if args.set == "compleib":
        models = [
            d
            for d in models
            if d.get("time") == "continuous" and stabilizable(np.array(d["A"], float), np.array(d["B"], float))
        ]
    if args.only:
        models = [d for d in models if d["name"] in args.only]
    width = max([6] + [len(d["name"]) for d in models])
    results = {}
    for d in models:
        n = len(d["A"])
        reason = f"n = {n} > --max-n {args.max_n}" if n > args.max_n else None
        reason = reason or (skip_reason(d) if args.set != "compleib" else None)
        r = dict(outcome="skipped", error=reason, seconds=0.0) if reason else run(d, {"probe": args.probe})
        results[d["name"]] = r
        detail = (
            r["error"]
            if r["outcome"] in ("refused", "skipped")
            else f"error {r['error']:.1e} estimate {r['estimate']:.1e}"
        )
        print(
            f"{d['name']:<{width}} n={d['n']:>2} m={d['m']}  {r['outcome']:<8} {detail}  ({r['seconds']:.1f} s)",
            flush=True,
        )
    counts = {
        k: sum(r["outcome"] == k for r in results.values()) for k in ("ok", "loose", "refused", "WRONG", "skipped")
    }
    run_ = len(results) - counts["skipped"]
    print(
        f"\n{run_} models run ({counts['skipped']} skipped): "
        + ", ".join(f"{k} {v}" for k, v in counts.items())
        + f"; learned to 1e-5: {counts['ok'] / max(run_, 1):.0%}"
    )
    if args.json:
        pathlib.Path(args.json).write_text(json.dumps(results, indent=1))


if __name__ == "__main__":
    main()
