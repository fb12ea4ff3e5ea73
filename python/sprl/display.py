"""Results as tables in a notebook: one row builder per result, rendered as Markdown or HTML.

A result class returns its header and rows from ``_table()``; ``_repr_markdown_`` and ``_repr_html_``
(what Jupyter calls) both come from :func:`markdown` and :func:`html`, so the two never disagree.
"""

from __future__ import annotations

import html as _html
from collections.abc import Sequence
from typing import Any

import numpy as np

__all__ = ["Tabular", "cell", "markdown", "html"]


def cell(value: Any) -> str:
    """A value as table text: numbers to 3 significant digits, small matrices inline, larger ones by shape."""
    if value is None:
        return "—"
    if isinstance(value, (bool, np.bool_)):
        return "yes" if value else "no"
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    if isinstance(value, (float, np.floating)):
        return f"{float(value):.3g}"
    if isinstance(value, np.ndarray):
        if value.size > 6:
            return f"array {value.shape[0]}×{value.shape[1]}" if value.ndim == 2 else f"array {value.shape}"
        rows = np.atleast_2d(value)
        return "[" + "; ".join(", ".join(f"{v:.6g}" for v in r) for r in rows) + "]"
    return str(value)


def markdown(header: Sequence[str], rows: Sequence[Sequence[Any]]) -> str:
    """A Markdown table (pipes in cells escaped)."""
    esc = lambda v: cell(v).replace("|", "\\|")  # noqa: E731
    lines = ["| " + " | ".join(h.replace("|", "\\|") for h in header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(esc(v) for v in r) + " |" for r in rows]
    return "\n".join(lines)


def html(header: Sequence[str], rows: Sequence[Sequence[Any]]) -> str:
    """An HTML table (cells escaped)."""
    head = "".join(f"<th>{_html.escape(h)}</th>" for h in header)
    body = "".join("<tr>" + "".join(f"<td>{_html.escape(cell(v))}</td>" for v in r) + "</tr>" for r in rows)
    return f"<table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>"


class Tabular:
    """A result that shows itself as a table in a notebook: subclasses give ``_table() -> (header, rows)``.

    Examples
    --------
    >>> import sprl
    >>> p = sprl.paper_example(epsilon=0.1)
    >>> gains = sprl.CompositeGains.from_regulators(sprl.initial_regulator(p), sprl.terminal_regulator(p))
    >>> metrics = sprl.compare(sprl.simulate_composite(p, gains), sprl.solve_exact(p))
    >>> print(metrics._repr_markdown_())
    | cost | optimal cost | relative gap | terminal error | max \\|x − x*\\| | max \\|u − u*\\| | warnings |
    |---|---|---|---|---|---|---|
    | 1.17 | 1.17 | 0.00383 | 0.00179 | 0.00213 | 0.0095 | — |
    """

    def _table(self) -> tuple[Sequence[str], Sequence[Sequence[Any]]]:
        raise NotImplementedError

    def _repr_markdown_(self) -> str:
        return markdown(*self._table())

    def _repr_html_(self) -> str:
        return html(*self._table())
