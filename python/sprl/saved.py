"""Saved controllers: a composite's gains, or a deployable controller, in a documented, versioned file.

Learn on the bench, deploy on the target: :func:`save` writes a :class:`CompositeGains` or a
:class:`Controller` to one ``.npz`` file, and :func:`load` reads it back in any process with a compatible
sprl. The file is numpy's ``npz`` (read with ``allow_pickle=False``: loading a file never runs code) with

* arrays ``Ka``, ``Kb`` (m, n), ``Ma``, ``Mb`` (n, n), and for a controller ``x0``, ``xT`` (n,); for a
  second-order composite also each end's coefficients and rates, ``initial_A``, ..., ``terminal_R_rate``
  (:attr:`sprl.EndCoefficients.FIELDS`);
* ``meta``, a JSON string: ``format`` (``"sprl.gains"`` or ``"sprl.controller"``), ``version``
  (:data:`FORMAT_VERSION`), ``sprl_version``, ``source`` (``"model"`` or ``"learned"``), for a controller
  ``horizon``, ``t0``, ``form`` (its name and options) and ``sample_time``, and the caller's ``metadata``.

A controller is rebuilt from exactly these numbers by the same core law, so it reproduces
``u = ctrl(t, x)`` bit for bit. A file of a newer format version is refused. Second-order files are
version 2 (a version-1 reader would drop the correction and deploy the first-order law); first-order
files stay version 1.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from . import _core
from .composite import FORMS, CompositeGains, Controller, Replanned
from .errors import InvalidArgumentError
from .layers import SIDES, EndCoefficients

__all__ = ["save", "load", "FORMAT_VERSION"]

#: The newest format version this sprl writes and reads (2: second-order composites; first-order files
#: are written as version 1, which older sprl reads).
FORMAT_VERSION = 2

_GAINS, _CONTROLLER = "sprl.gains", "sprl.controller"


def save(obj: CompositeGains | Controller, path: str | Path, *, metadata: dict | None = None) -> Path:
    """Writes ``obj`` (gains or a controller) to ``path`` (``.npz`` is appended when missing).

    Parameters
    ----------
    obj : CompositeGains or Controller
    path : str or Path
    metadata : dict, optional
        JSON-serializable notes kept with the file (e.g. the learned gains' error estimates).

    Returns
    -------
    Path
        The file written.

    Examples
    --------
    >>> import sprl, tempfile, os
    >>> p = sprl.paper_example(epsilon=0.1)
    >>> ctrl = sprl.learn_regulators(p).controller()
    >>> f = sprl.save(ctrl, os.path.join(tempfile.mkdtemp(), "ctrl"))
    >>> bool(sprl.load(f)(0.3, [0.4]) == ctrl(0.3, [0.4]))
    True
    """
    if isinstance(obj, Controller):
        gains, kind = obj.gains, _CONTROLLER
    elif isinstance(obj, CompositeGains):
        gains, kind = obj, _GAINS
    else:
        hint = "; a LearningResult saves itself: result.save(path)" if hasattr(obj, "composite_gains") else ""
        raise InvalidArgumentError(f"save takes CompositeGains or a Controller, got {type(obj).__name__}{hint}")
    meta: dict[str, Any] = {
        "format": kind,
        "version": gains.order,
        "sprl_version": _core.VERSION,
        "source": gains.source,
        "metadata": metadata or {},
    }
    arrays = {"Ka": gains.Ka, "Kb": gains.Kb, "Ma": gains.Ma, "Mb": gains.Mb}
    for side, end in zip(SIDES, gains.ends or ()):
        arrays.update({f"{side}_{name}": getattr(end, name) for name in EndCoefficients.FIELDS})
    if isinstance(obj, Controller):
        form = obj.form
        meta.update(
            horizon=obj.horizon,
            t0=obj.t0,
            form={"name": form.name, **form._options()},
            sample_time=obj.sample_time if isinstance(form, Replanned) else None,
        )
        arrays.update(x0=obj.x0, xT=obj.xT)
    try:
        text = json.dumps(meta, allow_nan=False)
    except (TypeError, ValueError) as exc:
        raise InvalidArgumentError(f"metadata must be JSON-serializable with finite numbers: {exc}") from None
    path = Path(path)
    if path.suffix != ".npz":
        path = path.with_name(path.name + ".npz")
    np.savez(path, meta=np.array(text), **arrays)
    return path


def load(path: str | Path) -> CompositeGains | Controller:
    """Reads a file written by :func:`save`: the :class:`CompositeGains` or :class:`Controller` it holds.

    Raises
    ------
    InvalidArgumentError
        Not an sprl file, a newer format version than this sprl reads, or missing fields.
    """
    try:
        with np.load(Path(path), allow_pickle=False) as data:
            arrays = {k: np.array(data[k]) for k in data.files}
    except (OSError, ValueError) as exc:
        raise InvalidArgumentError(f"{path}: not a file sprl.save wrote ({exc})") from None
    try:
        meta = json.loads(str(arrays.pop("meta")))
        kind, version = meta["format"], int(meta["version"])
    except (KeyError, TypeError, ValueError) as exc:
        raise InvalidArgumentError(f"{path}: not a file sprl.save wrote (no valid meta: {exc})") from None
    if kind not in (_GAINS, _CONTROLLER):
        raise InvalidArgumentError(f"{path}: unknown format {kind!r}")
    if version > FORMAT_VERSION:
        raise InvalidArgumentError(
            f"{path}: format version {version} is newer than this sprl reads ({FORMAT_VERSION}; written by sprl "
            f"{meta.get('sprl_version')}): upgrade sprl"
        )
    try:
        ends = None
        if version >= 2:
            ends = tuple(EndCoefficients(*(arrays[f"{side}_{f}"] for f in EndCoefficients.FIELDS)) for side in SIDES)
        gains = CompositeGains(arrays["Ka"], arrays["Kb"], arrays["Ma"], arrays["Mb"], meta["source"], ends)
        if kind == _GAINS:
            return gains
        options = dict(meta["form"])
        name = options.pop("name")
        form = type(FORMS[name])(**options)
        return gains.controller(
            horizon=meta["horizon"],
            x0=arrays["x0"],
            xT=arrays["xT"],
            form=form,
            sample_time=meta["sample_time"],
            t0=meta["t0"],
        )
    except (KeyError, TypeError) as exc:
        raise InvalidArgumentError(f"{path}: a field is missing or malformed ({exc})") from None
