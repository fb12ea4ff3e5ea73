"""Model-free learning of both boundary-layer regulators (the paper's
Section IV, off-policy policy iteration of Jiang & Jiang 2012), with an
error estimate on every learned gain.

Exploration runs on the plant under the behaviour input
``u = -K_e x + e(t)``, with ``e`` a sum of sinusoids. The initial regulator
is learned from a window ``[0, w]``; the terminal regulator from
``[T - w, T]`` read backwards in time, which is exactly the data of the
reversed pair ``(-A(1), -B(1))``. Within a window the plant drifts; by
default (``drift="auto"``) the regression also models that drift as linear
in time, so the gain it converges to is the endpoint's with an O((w/T)²)
remainder, and the frozen model is kept only where it estimates better. Policy iteration,
the error estimate and the choice of window run in the Rust core.

The package holds one concept per module: ``options``, ``probe``,
``episode``, ``explore``, ``regulator``, ``result``, ``regulators`` (both
regulators from a plant) and ``recorded`` (from measurements).
"""

from .bound import CompositeBound as CompositeBound
from .episode import Episode as Episode
from .episode import estimate_pair as estimate_pair
from .episode import rows_from_samples as rows_from_samples
from .explore import explore as explore
from .options import DEFAULT_MAX_ERROR as DEFAULT_MAX_ERROR
from .options import DEFAULT_MAX_WINDOW as DEFAULT_MAX_WINDOW
from .options import LearningOptions as LearningOptions
from .probe import ProbeDesign as ProbeDesign
from .recorded import learn_from_recorded as learn_from_recorded
from .recorded import learn_regulators_from_recorded as learn_regulators_from_recorded
from .regulator import ErrorEstimate as ErrorEstimate
from .regulator import LearnedRegulator as LearnedRegulator
from .regulator import PairRates as PairRates
from .regulator import WindowTrial as WindowTrial
from .regulator import learn_regulator as learn_regulator
from .regulators import learn_regulators as learn_regulators
from .result import LearningResult as LearningResult

__all__ = [
    "DEFAULT_MAX_WINDOW",
    "DEFAULT_MAX_ERROR",
    "LearningOptions",
    "Episode",
    "ErrorEstimate",
    "WindowTrial",
    "ProbeDesign",
    "LearnedRegulator",
    "PairRates",
    "CompositeBound",
    "LearningResult",
    "explore",
    "learn_regulator",
    "learn_regulators",
    "learn_from_recorded",
    "learn_regulators_from_recorded",
    "rows_from_samples",
    "estimate_pair",
]
