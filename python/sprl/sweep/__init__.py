"""Studies: a grid of independent runs (``sprl sweep``), on Dask.

A study file names a base problem, the axes of the grid and what to compute
per run::

    problem = "examples/paper.toml"   # relative to the study file; or an inline [problem] table
    [axes]
    epsilon = [0.5, 0.2, 0.1]          # or horizon; lists, or {start, stop, num, scale = "log"}
    seed = [0, 1, 2, 3]                # or {start = 0, stop = 4}; any [learning] key too
    [outputs]
    forms = ["feedback", "replanned"]  # composite forms to run (model-based and learned)
    orders = [1, 2]                    # add the second-order composites (of the forms that have one)
    learning = true                    # learn the gains (false: model-based only)
    plot = ["window"]                  # error against these axes, besides epsilon

Each run is a pure function of its grid point: the seed of a run without a
``seed`` axis comes from ``numpy.random.SeedSequence(study_seed).spawn``,
indexed by its place in the full grid, so results do not depend on the
scheduling, the number of workers or resumption. A run that raises a typed
sprl error is a row with the error's type and message.

Outputs (in ``--out``):

* ``runs.csv``: one row per run, appended as runs complete, so an
  interrupted study loses only the runs in flight; a rerun skips the runs
  already there (keyed by grid point). CSV rather than Parquet: rows are
  flat scalars, appending needs no rewrite (resumption), and it adds no
  dependency; gains are JSON in their cells.
* ``summary.csv``: mean, standard deviation and count per grid point over
  the ``seed`` axis.
* ``error_vs_epsilon.png`` (with an ``epsilon`` or ``horizon`` axis): the
  composites' state error against ε, mean and a band of ±1 standard
  deviation over seeds, with fitted slopes and their 95 % intervals; and
  ``error_vs_<axis>.png`` for each ``plot`` axis.

The engine is Dask distributed: a ``LocalCluster`` of single-threaded worker
processes sized to the machine by default, or an existing cluster by its
scheduler address. ``inline=True`` runs in this process (no Dask).
"""

from .engine import SINGLE_THREAD_ENV as SINGLE_THREAD_ENV
from .engine import SweepResult as SweepResult
from .engine import local_cluster as local_cluster
from .engine import sweep as sweep
from .run import run_point as run_point
from .study import PROBLEM_AXES as PROBLEM_AXES
from .study import Study as Study
from .study import columns as columns
from .study import grid_points as grid_points
from .study import load_study as load_study
from .study import parse_study as parse_study
from .table import slope_with_interval as slope_with_interval

__all__ = ["Study", "SweepResult", "load_study", "parse_study", "sweep", "grid_points", "run_point"]
