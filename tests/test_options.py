"""LearningOptions: every bad type or range is refused on construction, naming the option."""

import pytest

from sprl import InvalidArgumentError, LearningOptions


@pytest.mark.parametrize(
    "kw, word",
    [
        (dict(tol=0.0), "tol"),
        (dict(tol=float("nan")), "tol"),
        (dict(rank_rtol=0.0), "rank_rtol"),
        (dict(rank_rtol=1.0), "rank_rtol"),
        (dict(max_window=-1.0), "max_window"),
        (dict(max_window=float("nan")), "max_window"),
        (dict(sines=True), "sines"),
        (dict(window=True), "window"),
        (dict(seed=True), "seed"),
        (dict(seed=-1), "seed"),
        (dict(seed=1.5), "seed"),
        (dict(substeps=0), "substeps"),
        (dict(substeps=2.0), "substeps"),
        (dict(interval=0.0), "interval"),
        (dict(interval="0.01"), "interval"),
        (dict(max_iter=1), "max_iter"),
        (dict(window="long"), "window"),
        (dict(window=-2.0), "window"),
        (dict(row_margin=0.5), "row_margin"),
        (dict(amplitude=-0.1), "amplitude"),
    ],
)
def test_bad_options_are_refused_on_construction(kw, word):
    # tol = 0, rank_rtol = 0, max_window = -1 and booleans for sines, window and seed used to pass.
    with pytest.raises(InvalidArgumentError, match=word):
        LearningOptions(**kw)


def test_defaults_and_auto_are_valid():
    assert LearningOptions().tol == 1e-10
    assert LearningOptions(window="auto", max_window=5.0).window == "auto"
