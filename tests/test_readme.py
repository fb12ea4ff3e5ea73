"""The README's Python example must keep running as written."""

import re
from pathlib import Path


def test_readme_python_example_runs():
    text = (Path(__file__).resolve().parents[1] / "README.md").read_text(encoding="utf-8")
    blocks = re.findall(r"```python\n(.*?)```", text, re.S)
    assert blocks, "README lost its Python example"
    for code in blocks:
        exec(compile(code, "README.md", "exec"), {"__name__": "readme"})


def test_docs_getting_started_matches_readme():
    """The site's getting-started page shows the README's commands, verbatim."""
    root = Path(__file__).resolve().parents[1]
    readme = (root / "README.md").read_text(encoding="utf-8")
    page = (root / "docs" / "index.md").read_text(encoding="utf-8")
    commands = re.findall(r"```bash\n(.*?)\n```", page, re.S)
    assert len(commands) == 3, "docs/index.md should show the install, test and docs commands"
    for command in commands:
        assert f"```bash\n{command}\n```" in readme, f"docs/index.md shows a command the README lacks: {command}"


def test_docs_python_blocks_run():
    """Every Python block on the hand-written pages runs as written (gallery pages run in the docs build)."""
    docs = Path(__file__).resolve().parents[1] / "docs"
    pages = [p for p in sorted(docs.rglob("*.md")) if "gallery" not in p.parts]
    ran = 0
    for page in pages:
        for code in re.findall(r"```python\n(.*?)```", page.read_text(encoding="utf-8"), re.S):
            exec(compile(code, str(page.relative_to(docs)), "exec"), {"__name__": "docs"})
            ran += 1
    assert ran >= 2
