"""The ``sprl`` command line: ``sprl solve``, ``sprl sweep`` and ``sprl reproduce``."""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

from .errors import InvalidArgumentError, SprlError

__all__ = ["main"]


def _progress(quiet: bool):
    start = time.perf_counter()

    def say(msg: str) -> None:
        if not quiet:
            print(f"[{time.perf_counter() - start:6.1f}s] {msg}", file=sys.stderr, flush=True)

    return say


def _fmt(m) -> str:
    return "[" + "; ".join(" ".join(f"{v:.6g}" for v in row) for row in m) + "]"


#: Exit status when the model-based part succeeded and learning failed.
LEARNING_FAILED = 3

#: Exit status when a result lies beyond its theory (the summary's ``warnings``).
RESULT_WARNING = 4


def _solve(args) -> int:
    # Imported here, not at the top, so that `sprl --help` starts fast.
    from dataclasses import replace

    from .composite import as_form
    from .exact import MAX_POINTS
    from .problem_file import load_problem
    from .summary import solve_problem

    if not 2 <= args.points <= MAX_POINTS:
        raise InvalidArgumentError(f"--points must be between 2 and {MAX_POINTS}, got {args.points}")
    _check_outputs(args)
    form = as_form(args.form)
    pf = load_problem(args.problem)
    options = pf.learning if args.seed is None else replace(pf.learning, seed=args.seed)
    runs: dict = {}
    summary = solve_problem(
        pf.problem,
        options=options,
        learning=not args.no_learning,
        points=args.points,
        form=form,
        order=args.order,
        progress=_progress(args.quiet),
        runs=runs,
    )
    print(
        f"problem {args.problem}: n = {summary['states']}, m = {summary['inputs']}, "
        f"T = {summary['horizon']:g} (epsilon = {summary['epsilon']:.4g}), form {summary['form']}"
    )
    print(f"  model   K_a = {_fmt(summary['model']['Ka'])}  K_b = {_fmt(summary['model']['Kb'])}")
    failed = "learned" in summary and "error" in summary["learned"]
    lr = summary.get("learned", {})
    if "errors" not in lr and failed:
        err = lr["error"]
        print(f"  learned: failed ({err['type']}): {err['message']}")
    elif lr:
        est, win = lr["error_estimate"], lr["window"]
        for side, key in (("initial", "K_a"), ("terminal", "K_b")):
            gain = lr["Ka"] if side == "initial" else lr["Kb"]
            if gain is None:
                err = lr["errors"][side]
                print(f"  learned {key}: failed ({err['type']}): {err['message']}")
                continue
            print(
                f"  learned {key} = {_fmt(gain)}  estimated relative error {est[side]['total']:.1e} "
                f"({est[side]['limited_by']}), {lr['gain'][side]}, window {win[side]:g}, "
                f"{lr['iterations'][side]} iterations, K0 from {lr['initial_gain_source'][side]}"
            )
        print(f"          seed {lr['seed']}" + ("; the learned composite needs both gains" if failed else ""))
    print(f"  optimal cost J* = {summary['optimal']['cost']:.8g}")
    for key, m in summary["composite"].items():
        print(
            f"  {key:18s} J = {m['cost']:.8g}  |x(T)-xT| = {m['terminal_error']:.2e}  "
            f"max|x-x*| = {m['max_state_error']:.2e}  max|u-u*| = {m['max_control_error']:.2e}"
        )
    for key, err in summary["composite_errors"].items():
        print(f"  {key:18s} not built ({err['type']}): {err['message']}")
    for w in summary["warnings"]:
        print(f"  warning: {w}")
    if args.json:
        _write_atomic(args.json, json.dumps(_finite(summary), indent=1, allow_nan=False).encode("utf-8"))
        print(f"  wrote {args.json}")
    if args.plot:
        _plot(runs, args.plot)
        print(f"  wrote {args.plot}")
    if args.save:
        for path in _save(runs["run"], form, Path(args.save), args.order):
            print(f"  wrote {path}")
    if failed:
        return LEARNING_FAILED
    return RESULT_WARNING if summary["warnings"] else 0


def _save(run, form, folder: Path, order: int = 1) -> list:
    """The model-based and (when both gains were learned) learned controllers of ``order``, saved in
    ``folder``."""
    from .composite import CompositeGains
    from .saved import save

    folder.mkdir(parents=True, exist_ok=True)
    p = run.problem
    sources = {"model": run.model if order == 1 else CompositeGains.from_problem(p, order=order)}
    if run.learned is not None and run.learned.complete:
        sources["learned"] = run.learned.composite_gains(order)
    return [
        save(gains.controller(horizon=p.horizon, x0=p.x0, xT=p.xT, form=form), folder / f"{name}.npz")
        for name, gains in sources.items()
    ]


def _finite(obj):
    """The summary with every non-finite number replaced by None (JSON has no inf or nan)."""
    if isinstance(obj, float):
        return obj if obj == obj and obj not in (float("inf"), float("-inf")) else None
    if isinstance(obj, dict):
        return {k: _finite(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_finite(v) for v in obj]
    return obj


def _check_outputs(args) -> None:
    """Refuses, before any work, output paths that cannot be written or would clobber the input."""
    source = Path(args.problem).resolve()
    if args.save is not None:
        folder = Path(args.save)
        if not args.save or (folder.exists() and not folder.is_dir()):
            raise InvalidArgumentError(f"--save {args.save!r}: name a folder (it is created if missing)")
    for flag, value in (("--json", args.json), ("--plot", args.plot)):
        if value is None:
            continue
        if not value:
            raise InvalidArgumentError(f"{flag} needs a file name")
        path = Path(value)
        if path.exists() and not path.is_file():
            raise InvalidArgumentError(f"{flag} {value}: not a regular file (a directory or a device); name a file")
        if path.resolve() == source:
            raise InvalidArgumentError(f"{flag} {value} is the problem file itself; name another file")
        parent = path.resolve().parent
        if not parent.is_dir() or not os.access(parent, os.W_OK):
            raise InvalidArgumentError(f"{flag} {value}: the folder {parent} does not exist or is not writable")
        if flag == "--plot":
            from matplotlib.backend_bases import FigureCanvasBase

            formats = FigureCanvasBase.get_supported_filetypes()
            suffix = path.suffix.lstrip(".").lower()
            if suffix not in formats:
                raise InvalidArgumentError(
                    f"--plot {value}: name the format by the file's extension, one of "
                    f"{', '.join(sorted(formats))} (e.g. out.png)"
                )


def _write_atomic(path: str, data: bytes) -> None:
    """Writes to a temporary file beside ``path`` and renames it: a reader sees the old file or the new
    one, never a truncated one (a full disk leaves the old file)."""
    import tempfile

    target = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", dir=target.resolve().parent)
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            # mkstemp's file is 0600; the result gets the mode open() would give it (0666 less the umask).
            umask = os.umask(0)
            os.umask(umask)
            os.fchmod(f.fileno(), 0o666 & ~umask)
            os.fsync(f.fileno())
        os.replace(tmp, target)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise


def _plot(runs: dict, path: str) -> None:
    from .plotting import compare

    labels = {
        "model": "model-based composite",
        "model_replanned": "model-based, re-planned",
        "learned": "learned composite",
        "learned_replanned": "learned, re-planned",
    }
    import io

    keys = [k for k in labels if k in runs]
    fig = compare(runs["exact"], *(runs[k] for k in keys), labels=[f"{labels[k]} ({runs[k].form})" for k in keys])
    buf = io.BytesIO()
    fig.savefig(buf, dpi=100, format=Path(path).suffix.lstrip(".").lower())
    _write_atomic(path, buf.getvalue())


def _sweep(args) -> int:
    from .sweep import sweep

    if not args.out:
        raise InvalidArgumentError("--out needs a folder")
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise InvalidArgumentError(f"--out {args.out} is not a folder")
    res = sweep(
        args.study,
        client=args.scheduler,
        out=out,
        inline=args.inline,
        workers=args.workers,
        chunk=args.chunk,
        progress=_progress(args.quiet),
    )
    failed = sum(1 for r in res.rows if r.get("error_type"))
    print(f"study {args.study}: {len(res.rows)} runs ({res.skipped} resumed, {failed} failed) in {res.seconds:.1f} s")
    for path in res.files.values():
        print(f"  wrote {path}")
    return 0


def _reproduce(args) -> int:
    from .reproduction import reproduce

    rep = reproduce(args.out, progress=_progress(args.quiet))
    print(f"wrote {rep.figure}, {rep.error_plot} and {rep.report} in {rep.seconds:.1f} s")
    for g in rep.gains:
        print(f"  epsilon = {g['epsilon']:g}: learned K_a = {g['Ka']:.5f}, K_b = {g['Kb']:.5f}")
    print(f"  error-vs-epsilon slopes: model {rep.slope_model:.3f}, learned {rep.slope_learned:.3f}")
    print(f"  second order:            model {rep.slope_model2:.3f}, learned {rep.slope_learned2:.3f}")
    return 0


def _core_forms() -> tuple[str, ...]:
    from ._core import FORMS

    return tuple(FORMS)


def build_parser() -> argparse.ArgumentParser:
    from . import __version__

    p = argparse.ArgumentParser(
        prog="sprl",
        # Plain text: the module docstring's markup reads badly in a terminal.
        description="Fixed-endpoint optimal control of linear time-varying systems, learned from data: "
        "sprl solve PROBLEM.toml, sprl sweep STUDY.toml --out DIR, sprl reproduce.",
        epilog="Run 'sprl COMMAND --help' for a command's options.",
    )
    p.add_argument("--version", action="version", version=f"sprl {__version__}")
    sub = p.add_subparsers(dest="command", required=True)
    s = sub.add_parser("solve", help="solve one TOML problem: exact optimum, composites, learning")
    s.add_argument("problem", help="TOML problem file")
    s.add_argument("--json", metavar="OUT.json", help="write the summary as JSON")
    s.add_argument("--plot", metavar="OUT.png", help="plot the exact optimum and every composite, with a legend")
    s.add_argument(
        "--save",
        metavar="DIR",
        help="save the model-based and learned controllers in --form as DIR/model.npz and DIR/learned.npz "
        "(sprl.load reads them)",
    )
    s.add_argument("--seed", type=int, help="exploration seed (overrides the file's [learning] seed)")
    s.add_argument(
        "--form",
        default="feedback",
        choices=list(_core_forms()),
        help="composite form of the model and learned entries (default feedback)",
    )
    s.add_argument(
        "--order",
        type=int,
        choices=[1, 2],
        default=1,
        help="2: also run the second-order composites (O(eps^2)) in --form, as model_order2 and learned_order2; "
        "--save then saves them",
    )
    s.add_argument("--points", type=int, default=201, help="samples of the optimal trajectory in the JSON")
    s.add_argument("--no-learning", action="store_true", help="model-based results only")
    s.add_argument("--quiet", action="store_true", help="no progress messages")
    s.set_defaults(func=_solve)
    w = sub.add_parser("sweep", help="run a study: a grid of runs over epsilon, seeds and learning options, on Dask")
    w.add_argument("study", help="TOML study file")
    w.add_argument("--out", required=True, help="output folder (runs.csv, summary.csv, plots); reruns resume")
    w.add_argument(
        "--scheduler", metavar="tcp://HOST:PORT", help="an existing Dask scheduler (default: a local cluster)"
    )
    w.add_argument("--workers", type=int, help="local cluster size (default: the machine's cores)")
    w.add_argument("--chunk", type=int, help="runs per Dask task (default: automatic)")
    w.add_argument("--inline", action="store_true", help="run in this process, without Dask")
    w.add_argument("--quiet", action="store_true", help="no progress messages")
    w.set_defaults(func=_sweep)
    r = sub.add_parser("reproduce", help="reproduce the paper's simulation example")
    r.add_argument("--out", default="reproduction", help="output folder (default ./reproduction)")
    r.add_argument("--quiet", action="store_true", help="no progress messages")
    r.set_defaults(func=_reproduce)
    return p


def main(argv: list[str] | None = None) -> int:
    """Runs the command line; returns the exit status: 0, 1 (an internal error, a bug), 2 (an
    error in the input), 3 (learning failed, the model-based results were still written), 4 (a
    result lies beyond its theory: the summary's warnings), 130 (interrupted), 141 (the output
    pipe closed)."""
    import warnings

    args = build_parser().parse_args(argv)
    try:
        # One line per error: numpy's floating-point warnings never reach stderr.
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            import numpy as np

            with np.errstate(all="ignore"):
                return args.func(args)
    except BrokenPipeError:
        # `sprl solve ... | head`: the reader left. Silence the flush at exit too.
        try:
            sys.stdout = open(os.devnull, "w")  # noqa: SIM115
        except OSError:
            pass
        return 128 + 13
    except KeyboardInterrupt:
        print("sprl: interrupted", file=sys.stderr)
        return 128 + 2
    except SprlError as exc:
        print(f"sprl: error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:
        print(f"sprl: error: {exc}", file=sys.stderr)
        return 2
    except (RecursionError, MemoryError, OverflowError) as exc:
        print(
            f"sprl: error: the input is too large or too deeply nested ({type(exc).__name__}); simplify it",
            file=sys.stderr,
        )
        return 2
    except Exception as exc:  # a bug: one line, not a traceback (SPRL_DEBUG=1 shows it)
        if os.environ.get("SPRL_DEBUG"):
            raise
        print(
            f"sprl: error: internal error ({type(exc).__name__}: {str(exc)[:300]}); please report it with the "
            "input that caused it",
            file=sys.stderr,
        )
        return 1


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
