"""Reproducible Monte Carlo experiments (thesis Chapter 5): the studies, the verdict rule,
the runner, store, sweep and report.

    python -m uhs_lab experiment loop_closing --runs 20 --jobs 2 --out results/
    python -m uhs_lab experiment loop_closing --backend ray --address auto --out results/
    python -m uhs_lab report results/
"""

from dataclasses import replace
from pathlib import Path

from uhs_lab.experiments.claims import Claim, Experiment, all_of
from uhs_lab.experiments.labels import Config
from uhs_lab.experiments.runner import execute
from uhs_lab.experiments.spec import NoiseSpec, Replay, RunSpec
from uhs_lab.experiments.store import ResultsStore
from uhs_lab.experiments.studies import EXPERIMENTS
from uhs_lab.experiments.sweep import BACKENDS, read_table, run_one, run_specs
from uhs_lab.experiments.verdicts import Judgement, Verdict
from uhs_lab.experiments.versions import RESULTS_VERSION, code_version


def experiment_specs(name: str, runs: int | None = None, scale: str = "full") -> list[RunSpec]:
    """The specs of experiment ``name`` (see :data:`EXPERIMENTS`): ``runs`` seeds per
    configuration (default: the experiment's own at full scale, 1 at small scale)."""
    if name not in EXPERIMENTS:
        raise ValueError(f"experiment must be one of {sorted(EXPERIMENTS)}, got {name!r}")
    if scale not in ("small", "full"):
        raise ValueError(f"scale must be 'small' or 'full', got {scale!r}")
    if runs is None:
        runs = EXPERIMENTS[name].runs if scale == "full" else 1
    if runs < 1:
        raise ValueError(f"runs must be >= 1, got {runs}")
    specs = EXPERIMENTS[name].specs(runs, scale)
    if scale == "small":  # the report gives a smoke test's tables no verdicts
        specs = [replace(s, scale="small") for s in specs]
    return specs


def run_experiment(name: str, runs: int | None = None, jobs: int = 1,
                   out: str | Path = "results",
                   scale: str = "full", progress: bool = True, *, backend: str = "local",
                   address: str | None = None, retry: bool = True, reuse_stale: bool = False,
                   data_dir: str | Path | None = None, compute: bool = True,
                   only: tuple[str, ...] | None = None) -> list[dict]:
    """Run experiment ``name`` (see :data:`EXPERIMENTS`) and return the table rows;
    ``runs``: seeds per configuration (default: the experiment's own ``runs`` at full
    scale, 1 at small scale); the keyword options are those of :func:`run_specs`."""
    if jobs < 1:
        raise ValueError(f"jobs must be >= 1, got {jobs}")
    specs = experiment_specs(name, runs, scale)
    return run_specs(specs, out, jobs, progress,
                     backend=backend, address=address, retry=retry, reuse_stale=reuse_stale,
                     data_dir=data_dir, compute=compute, only=only)


__all__ = ["BACKENDS", "EXPERIMENTS", "RESULTS_VERSION", "Claim", "Config", "Experiment",
           "Judgement", "NoiseSpec", "Replay", "ResultsStore", "RunSpec", "Verdict", "all_of",
           "code_version", "execute", "experiment_specs", "read_table", "run_one", "run_specs",
           "run_experiment"]
