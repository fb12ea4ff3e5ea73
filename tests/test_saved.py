"""Saved controllers (sprl.save, sprl.load): a documented npz file that reloads in a fresh process and
reproduces u = ctrl(t, x) bit for bit."""

import json
import pathlib
import subprocess
import sys

import numpy as np
import pytest

import sprl

# Increasing sample times (the replanned form re-splits at each) and states near the trajectory.
TIMES = np.linspace(0.0, 9.9, 25)


def controls(ctrl, times=TIMES):
    rng = np.random.default_rng(0)
    return np.array([ctrl(t, 0.5 + 0.1 * rng.standard_normal(1)) for t in times])


@pytest.fixture(scope="module")
def learned():
    return sprl.learn_regulators(sprl.paper_example(epsilon=0.1))


@pytest.mark.parametrize("form", ["additive", "feedback", "switching", sprl.Replanned(replan_every=2)])
def test_a_saved_controller_reproduces_its_controls_in_a_fresh_process(learned, form, tmp_path):
    ctrl = learned.controller(form=form)
    path = sprl.save(ctrl, tmp_path / "ctrl", metadata={"estimate_Ka": learned.initial.error_estimate.total})
    assert path.suffix == ".npz"
    expected = controls(ctrl)
    script = (
        "import sys, numpy as np, sprl\n"
        "sys.path.insert(0, sys.argv[2])\n"
        "from test_saved import controls\n"
        "np.save(sys.argv[3], controls(sprl.load(sys.argv[1])))\n"
    )
    out = tmp_path / "u.npy"
    subprocess.run([sys.executable, "-c", script, str(path), str(pathlib.Path(__file__).parent), out], check=True)
    assert np.load(out).tobytes() == expected.tobytes()
    meta = json.loads(str(np.load(path)["meta"]))
    # First-order files stay version 1, which older sprl reads.
    assert meta["format"] == "sprl.controller" and meta["version"] == 1
    assert meta["metadata"]["estimate_Ka"] == learned.initial.error_estimate.total and meta["source"] == "learned"


def test_saved_gains_round_trip(learned, tmp_path):
    gains = learned.composite_gains()
    back = sprl.load(sprl.save(gains, tmp_path / "gains.npz"))
    assert isinstance(back, sprl.CompositeGains) and back.source == "learned"
    for name in ("Ka", "Kb", "Ma", "Mb"):
        assert getattr(back, name).tobytes() == getattr(gains, name).tobytes()


def test_files_that_are_not_ours_or_newer_are_refused(learned, tmp_path):
    path = sprl.save(learned.controller(), tmp_path / "ctrl")
    data = dict(np.load(path))
    meta = json.loads(str(data.pop("meta")))
    newer = tmp_path / "newer.npz"
    np.savez(newer, meta=np.array(json.dumps({**meta, "version": sprl.saved.FORMAT_VERSION + 1})), **data)
    with pytest.raises(sprl.InvalidArgumentError, match="newer than this sprl reads"):
        sprl.load(newer)
    foreign = tmp_path / "foreign.npz"
    np.savez(foreign, x=np.zeros(3))
    with pytest.raises(sprl.InvalidArgumentError, match="not a file sprl.save wrote"):
        sprl.load(foreign)
    pickled = tmp_path / "pickled.npz"
    np.savez(pickled, meta=np.array([{"format": "sprl.controller"}], dtype=object))
    with pytest.raises(sprl.InvalidArgumentError, match="not a file sprl.save wrote"):
        sprl.load(pickled)  # object arrays need pickle, which load never allows
    with pytest.raises(sprl.InvalidArgumentError, match="CompositeGains or a Controller"):
        sprl.save(object(), tmp_path / "result")
    with pytest.raises(sprl.InvalidArgumentError, match="JSON"):
        sprl.save(learned.controller(), tmp_path / "bad", metadata={"x": np.float32(1.0)})


def test_a_learning_result_saves_its_controller_with_what_it_measured(learned, tmp_path):
    for order in (1, 2):
        path = learned.save(tmp_path / f"learned{order}", order=order, metadata={"bench": "paper"})
        back = sprl.load(path)
        ctrl = learned.controller(order=order)
        assert back.gains.order == order and back(0.4, [0.3]).tobytes() == ctrl(0.4, [0.3]).tobytes()
        meta = json.loads(str(np.load(path)["meta"]))
        assert meta["version"] == order and meta["metadata"]["bench"] == "paper"
        side = meta["metadata"]["learning"]["terminal"]
        assert side["error_estimate"]["total"] == learned.terminal.error_estimate.total
        assert side["rates"]["rate_error"] == learned.terminal.rates.rate_error
    with pytest.raises(sprl.InvalidArgumentError, match="result.save"):
        sprl.save(learned, tmp_path / "result")
