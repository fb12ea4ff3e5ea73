"""griffe extension: turns the docstrings' Sphinx roles (``:func:`x```) into mkdocs cross-references.

The docstrings keep the roles (they read well in ``help()`` and IDEs); here a role whose target the API
page documents becomes a link, and any other (scipy, matplotlib, the standard library) inline code.
A link to a missing anchor would fail the strict build, so only targets found in the package are linked.
"""

from __future__ import annotations

import re
from pathlib import Path

import griffe

API_PAGE = Path(__file__).resolve().parents[1] / "reference" / "api.md"
ROLE = re.compile(r":(?:func|meth|class|attr|data|mod|exc|obj):`(~?)([\w.]+)`")


def _documented() -> set[str]:
    """The top-level names under ``sprl.`` that the API page renders (``::: sprl.X``)."""
    names = re.findall(r"^::: sprl\.(\w+)", API_PAGE.read_text(encoding="utf-8"), flags=re.M)
    return set(names)


class SphinxRoles(griffe.Extension):
    def __init__(self) -> None:
        self.documented = _documented()

    def _resolve(self, pkg: griffe.Module, target: str) -> str | None:
        rest = target.removeprefix("sprl.")
        if rest == target and "." in target and target.split(".")[0] not in pkg.members:
            return None  # another package's name
        for path in (rest, f"errors.{rest}"):
            parts = path.split(".")
            if parts[0] not in self.documented:
                continue
            try:
                obj = pkg[path]
            except (KeyError, griffe.AliasResolutionError, ValueError):
                continue
            if len(parts) > 1 and not obj.docstring:
                continue  # undocumented members get no anchor
            return f"sprl.{path}"
        return None

    def _rewrite(self, pkg: griffe.Module, text: str) -> str:
        def sub(m: re.Match) -> str:
            short, target = m.group(1), m.group(2)
            shown = target.rsplit(".", 1)[-1] if short else target
            anchor = self._resolve(pkg, target)
            return f"[`{shown}`][{anchor}]" if anchor else f"`{shown}`"

        return ROLE.sub(sub, text)

    def _walk(self, pkg: griffe.Module, obj: griffe.Object, seen: set[int]) -> None:
        if id(obj) in seen:
            return
        seen.add(id(obj))
        if obj.docstring is not None:
            obj.docstring.value = self._rewrite(pkg, obj.docstring.value)
        for member in obj.members.values():
            if not member.is_alias:
                self._walk(pkg, member, seen)

    def on_package(self, *, pkg: griffe.Module, **kwargs) -> None:
        self._walk(pkg, pkg, set())
