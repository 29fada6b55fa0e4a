"""Robustness sweeps: every technique across patients, tissues and faults, run on local
worker processes or a Ray cluster, resumable, summarized per technique and region.

::

    from massage_opt.sweep import load_sweep, run_sweep

    result = run_sweep(load_sweep("robustness"), "sweep_out")   # or engine="ray"
    print(result.summary.table())

A sweep file names the techniques, a grid and/or random samples of case parameters and the
run's settings (:mod:`massage_opt.sweep.spec`); each case is a pipeline run reduced to one
record (:mod:`massage_opt.sweep.case`); the engines run them where the cores are
(:mod:`massage_opt.sweep.engines`); the records stream into ``results.csv``
(:mod:`massage_opt.sweep.table`) and a summary, figures and a page close the run
(:mod:`massage_opt.sweep.summary`).
"""

from massage_opt.sweep.case import COLUMNS, run_case
from massage_opt.sweep.engines import ENGINES, make_engine
from massage_opt.sweep.run import SweepResult, rerun_case, run_sweep
from massage_opt.sweep.spec import PARAMETERS, Case, SweepSpec, load_sweep, parse_sweep
from massage_opt.sweep.summary import SweepSummary, summarize

__all__ = [
    "COLUMNS",
    "ENGINES",
    "PARAMETERS",
    "Case",
    "SweepResult",
    "SweepSpec",
    "SweepSummary",
    "load_sweep",
    "make_engine",
    "parse_sweep",
    "rerun_case",
    "run_case",
    "run_sweep",
    "summarize",
]
