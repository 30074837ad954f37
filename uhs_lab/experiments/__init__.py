"""Reproducible Monte Carlo experiments (thesis Chapter 5): definitions, runner, report.

    python -m uhs_lab experiment loop_closing --runs 20 --jobs 2 --out results/
    python -m uhs_lab report results/
"""

from uhs_lab.experiments.definitions import EXPERIMENTS, Claim, Experiment
from uhs_lab.experiments.runner import RunSpec, read_table, run_one, run_specs


def run_experiment(name: str, runs: int = 10, jobs: int = 1, out: str = "results",
                   scale: str = "full", progress: bool = True) -> list[dict]:
    """Run experiment ``name`` (see :data:`EXPERIMENTS`) and return the table rows."""
    if name not in EXPERIMENTS:
        raise ValueError(f"experiment must be one of {sorted(EXPERIMENTS)}, got {name!r}")
    if scale not in ("small", "full"):
        raise ValueError(f"scale must be 'small' or 'full', got {scale!r}")
    if runs < 1 or jobs < 1:
        raise ValueError(f"runs and jobs must be >= 1, got {runs}, {jobs}")
    return run_specs(EXPERIMENTS[name].specs(runs, scale), out, jobs, progress)


__all__ = ["EXPERIMENTS", "Claim", "Experiment", "RunSpec", "read_table", "run_one",
           "run_specs", "run_experiment"]
