"""Results as notebook tables: Markdown and HTML from one row builder, a failed side shown by its error."""

import numpy as np

import sprl
from sprl.display import cell, html, markdown


def test_markdown_and_html_carry_the_same_cells():
    header, rows = ("a|b", "K"), [[1.23456, np.array([[1.0, -2.0]])], [None, True]]
    md, ht = markdown(header, rows), html(header, rows)
    assert md.splitlines()[0] == "| a\\|b | K |"  # a pipe in a header or cell cannot split the row
    for r in rows:
        for v in r:
            assert cell(v) in md and cell(v) in ht
    assert "<th>a|b</th>" in ht and cell(np.zeros((3, 3))) == "array 3×3"


def test_a_learning_result_shows_both_sides_or_the_error():
    p = sprl.paper_example(epsilon=0.1)
    res = sprl.learn_regulators(p)
    md = res._repr_markdown_()
    assert md.count("\n") == 3 and "| initial | ce | [0.414214] |" in md and "| terminal |" in md
    assert res.initial._repr_html_().startswith("<table>")
    half = sprl.learn_regulators(
        sprl.Problem.create("[[-1 + 3*tau**6]]", [[1.0]], [[1.0]], [[1.0]], horizon=20.0, x0=[1.0], xT=[0.5]),
        sprl.LearningOptions(max_error=1e-6, max_growth=0),
    )
    assert "AccuracyError" in half._repr_markdown_()


def test_an_error_estimate_shows_every_part_its_json_has():
    # The core's class renders through sprl.display: the cells are the JSON parts, so total rebuilds.
    e = sprl.learn_regulators(sprl.paper_example(epsilon=0.1)).terminal.error_estimate
    parts = sprl.learning.regulator.estimate_parts(e)
    md, ht = e._repr_markdown_(), e._repr_html_()
    assert md.splitlines()[0] == "| total | statistical | drift | discretization | disagreement | limited by |"
    assert md.splitlines()[2] == "| " + " | ".join(cell(v) for v in parts.values()) + " |"
    assert ht.startswith("<table>") and all(f"<td>{cell(v)}</td>" in ht for v in parts.values())
