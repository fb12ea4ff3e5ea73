"""mkdocs hook: runs the gallery scripts and writes their pages, and writes the command-line
reference from the parser itself, so that neither can drift from the code.

Each script in ``examples/gallery/`` runs in a fresh process with ``SPRL_GALLERY_OUT`` set to its
output folder (where it saves its figures) and ``MPLBACKEND=Agg``; a script that fails fails the
build. ``SPRL_DOCS_QUICK=1`` asks the scripts for their quick settings (CI).
"""

from __future__ import annotations

import ast
import logging
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
GALLERY = ROOT / "examples" / "gallery"
log = logging.getLogger("mkdocs.hooks.gallery")


def _docstring(path: Path) -> tuple[str, str]:
    doc = ast.get_docstring(ast.parse(path.read_text(encoding="utf-8"))) or path.stem
    title, _, rest = doc.partition("\n")
    return title.strip().rstrip("."), rest.strip()


def _gallery(docs: Path) -> None:
    out_root = docs / "gallery"
    pages = []
    for script in sorted(GALLERY.glob("*.py")):
        out = out_root / script.stem
        # a fresh folder: a study left by an earlier build would be resumed, not rerun
        shutil.rmtree(out, ignore_errors=True)
        out.mkdir(parents=True)
        start = time.perf_counter()
        env = {**os.environ, "SPRL_GALLERY_OUT": str(out), "MPLBACKEND": "Agg"}
        proc = subprocess.run(
            [sys.executable, str(script)], cwd=ROOT, env=env, capture_output=True, text=True, timeout=900
        )
        if proc.returncode != 0:
            raise RuntimeError(f"gallery example {script.name} failed:\n{proc.stderr[-3000:]}")
        log.info("gallery: %s ran in %.1f s", script.name, time.perf_counter() - start)
        title, text = _docstring(script)
        figures = sorted(out.glob("*.png"))
        if not figures:
            raise RuntimeError(f"gallery example {script.name} wrote no figure into SPRL_GALLERY_OUT")
        body = [f"# {title}", "", text, "", "## Output", "", "```text", proc.stdout.strip(), "```", ""]
        body += [f"![{f.stem}]({script.stem}/{f.name})\n" for f in figures]
        code = script.read_text(encoding="utf-8")
        body += ["## Source", "", f"`examples/gallery/{script.name}`:", "", "```python", code.rstrip(), "```", ""]
        (out_root / f"{script.stem}.md").write_text("\n".join(body), encoding="utf-8")
        pages.append((script.stem, title, text.split("\n\n")[0].replace("\n", " "), figures))
    index = [
        "# Gallery",
        "",
        "Executed example scripts: the documentation build runs each one (`examples/gallery/`), so a broken "
        "example fails the build, and shows what it printed and drew.",
        "",
    ]
    index += ['<div class="grid cards" markdown>', ""]
    for stem, title, summary, figures in pages:
        thumb = f"[![{title}]({stem}/{figures[0].name}){{ loading=lazy }}]({stem}.md)" if figures else ""
        index += [f"-   **[{title}]({stem}.md)**", "", "    ---", "", f"    {thumb}", "", f"    {summary}", ""]
    index += ["</div>", ""]
    (out_root / "index.md").write_text("\n".join(index), encoding="utf-8")


def _cli_reference(docs: Path) -> None:
    from sprl.cli import build_parser  # the installed package, as the gallery scripts use it

    parser = build_parser()
    parts = [
        "# Command line and JSON",
        "",
        "Generated from the parser at build time (`docs/hooks/gallery.py`), so it cannot drift from the code.",
        "",
        "```text",
        parser.format_help().rstrip(),
        "```",
        "",
    ]
    sub = next(a for a in parser._actions if a.__class__.__name__ == "_SubParsersAction")
    for name, p in sub.choices.items():
        parts += [f"## `sprl {name}`", "", "```text", p.format_help().rstrip(), "```", ""]
    parts += ["## Exit status and JSON", "", '--8<-- "docs/snippets/json.md"', ""]
    (docs / "reference" / "cli.md").write_text("\n".join(parts), encoding="utf-8")


def on_pre_build(config, **kwargs):
    docs = Path(config["docs_dir"])
    _cli_reference(docs)
    _gallery(docs)
