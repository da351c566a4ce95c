"""Stages `robust` and `sweep`: a controller verified on many plants, on Dask.

`rotor robust` draws N plants from the identified parameters' distribution (the
identification's covariance), a ``--spread`` file and a bias-current range
(:mod:`.spread`), verifies the controller on each (:mod:`.evaluate`, the per-sample task:
stability at every speed, sensitivity peak and ISO 14839-3 zone, margins, unbalance response
and peak current) and writes the distribution of each figure, the zone probabilities and the
worst sample as a truth YAML for `rotor measure` (:mod:`.artifact`, :mod:`.truth_yaml`,
:mod:`.figures`). `rotor sweep` runs the same evaluation on a grid or random design
(:func:`.job.sweep_job`). :mod:`.driver` runs the tasks on a Dask LocalCluster or an
existing cluster, streaming results into a work file so that a run can resume.
"""

from __future__ import annotations

from .artifact import FORMAT, load_robust, read_done, summarise, work_path, worst_index
from .driver import client_for, evaluate_serial, run_dask
from .evaluate import METRICS, ZONES, Problem, Sample, evaluate, sample_model, verify_sample
from .job import Inputs, Job, execute, finish, read_inputs, robust_job, sweep_job
from .spread import Spread, combine, draw, parse_spread
from .truth_yaml import sample_truth

__all__ = [
    "FORMAT", "METRICS", "ZONES", "Inputs", "Job", "Problem", "Sample", "Spread",
    "client_for", "combine", "draw", "evaluate", "evaluate_serial", "execute", "finish",
    "load_robust", "parse_spread", "read_done", "read_inputs", "robust_job", "run_dask",
    "sample_model", "sample_truth", "summarise", "sweep_job", "verify_sample", "work_path",
    "worst_index",
]
