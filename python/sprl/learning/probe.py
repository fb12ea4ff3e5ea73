"""The exploration signal: a sum of sinusoids per input, its frequencies drawn
uniformly or log-spaced, and the design an episode used."""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from .options import LearningOptions


@functools.lru_cache(maxsize=64)
def _sinusoids(
    seed: int, m: int, sines: int, low: float, high: float, spacing: str, resolution: float = 0.0
) -> tuple[np.ndarray, np.ndarray]:
    # Seeding a Generator costs more than a short episode's whole RK4 run, and
    # sweeps over horizons reuse one seed: cache the (read-only) draws.
    rng = np.random.default_rng(seed)
    if spacing == "uniform":
        freqs = rng.uniform(-high, high, (m, sines))
    else:
        # m·sines values, log-spaced but at least `resolution` apart (closer ones are collinear over the
        # window), interleaved: every input spans the band.
        count = m * sines
        ratio = (high / low) ** (1 / max(count - 1, 1))
        grid = [low]
        for _ in range(count - 1):
            grid.append(max(grid[-1] * ratio, grid[-1] + resolution))
        freqs = np.array(grid).reshape(sines, m).T.copy()
    phases = rng.uniform(0.0, 2 * np.pi, (m, sines))
    freqs.flags.writeable = False
    phases.flags.writeable = False
    return freqs, phases


@dataclass(frozen=True)
class ProbeDesign:
    """The exploration signal an episode used: ``spacing`` ("uniform" or
    "log") over ``band`` (rad/s), ``sines`` per input at ``amplitude``, and
    where the band came from (``source``: "options", or "pre-run" with the
    behaviour loop's estimated eigenvalue magnitudes ``loop_band``)."""

    spacing: str
    band: tuple[float, float]
    sines: int
    amplitude: float
    seed: int
    source: str
    loop_band: tuple[float, float] | None = None
    resolution: float = 0.0

    def signal(self, m: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        freqs, phases = _sinusoids(
            self.seed, m, self.sines, float(self.band[0]), float(self.band[1]), self.spacing, float(self.resolution)
        )
        return freqs, phases, np.full(m, float(self.amplitude))


def _fixed_design(opts: LearningOptions) -> ProbeDesign:
    spacing = "log" if opts.probe == "log" else "uniform"
    low = float(opts.min_frequency) if spacing == "log" else 0.0
    return ProbeDesign(
        spacing, (low, float(opts.max_frequency)), int(opts.sines), float(opts.amplitude), int(opts.seed), "options"
    )


def _signal(n: int, m: int, opts: LearningOptions):
    return _fixed_design(opts).signal(m)
