"""python-control round trips: a :class:`sprl.Controller` as an I/O system for ``control.interconnect``
and ``control.input_output_response``, and a learned frozen pair as a ``StateSpace``.

python-control is optional (``pip install control``); these functions import it when called.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .errors import InvalidArgumentError

__all__ = ["iosystem", "pair_statespace"]


def _control() -> Any:
    try:
        import control
    except ImportError:
        raise ImportError("this needs python-control: pip install control (or pip install 'sprl[test]')") from None
    return control


def iosystem(controller, *, name: str = "sprl_controller") -> Any:
    """The controller ``u = c(t, x)`` as a static ``control.NonlinearIOSystem``.

    Its inputs are the plant's states ``x[0] ... x[n-1]`` and its outputs the controls
    ``u[0] ... u[m-1]``; it has no states. Times are absolute (the controller's ``t0``), as the
    integrator passes them.

    Parameters
    ----------
    controller : Controller
        In the additive, feedback or switching form. The replanned form re-splits at measured samples,
        which an adaptive integrator's stages are not: drive it in a sampled loop instead.
    name : str
        The system's name in an interconnection.

    Returns
    -------
    control.NonlinearIOSystem
    """
    control = _control()
    if controller.form.name == "replanned":
        raise InvalidArgumentError(
            "the replanned form re-splits at measured samples, which an adaptive integrator's stages are not: "
            "use the feedback form here, or call the controller in your own sampled loop"
        )
    m, n = controller.Ka.shape

    def output(t, _state, x, _params):
        return controller(t, np.asarray(x, dtype=float), sample=False)

    return control.nlsys(
        None,
        output,
        inputs=[f"x[{i}]" for i in range(n)],
        outputs=[f"u[{j}]" for j in range(m)],
        name=name,
    )


def pair_statespace(regulator, *, name: str | None = None) -> Any:
    """The learned frozen pair ``(Â, B̂)`` of a :class:`sprl.LearnedRegulator` as ``control.StateSpace``
    with ``C = I`` and ``D = 0`` (for the terminal regulator, the reversed pair ``(-A(1), -B(1))``, in which
    it was learned).

    Raises
    ------
    InvalidArgumentError
        When the data did not identify the pair (its estimate is NaN).
    """
    control = _control()
    A, B = regulator.A_estimate, regulator.B_estimate
    if not (np.all(np.isfinite(A)) and np.all(np.isfinite(B))):
        raise InvalidArgumentError("the data did not identify the frozen pair (its estimate is NaN)")
    n, m = B.shape
    return control.ss(A, B, np.eye(n), np.zeros((n, m)), name=name)
