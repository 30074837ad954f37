"""The studies: the thesis' Chapter 5 experiments, the project's extension of them and
its claims on recorded data, one module each (specs, configurations, claims), with their
notes in ``notes/NAME.md``.

:data:`EXPERIMENTS` lists them in the thesis' order, which the report follows.
"""

from __future__ import annotations

from uhs_lab.experiments.claims import Experiment
from uhs_lab.experiments.studies import (
    double_loop,
    gaussian_vs_nongaussian,
    landmark_distribution,
    loop_closing,
    loop_size,
    map_evolution,
    nearby_landmarks,
    noise_mismatch,
    particle_sweep,
    real_acfr,
    real_victoria_park,
)

EXPERIMENTS: dict[str, Experiment] = {e.name: e for e in (
    gaussian_vs_nongaussian.EXPERIMENT, nearby_landmarks.EXPERIMENT, noise_mismatch.EXPERIMENT,
    particle_sweep.EXPERIMENT, loop_closing.EXPERIMENT, loop_size.LOOP_SIZE,
    loop_size.LOOP_SIZE_EXTENSION, map_evolution.EXPERIMENT, landmark_distribution.EXPERIMENT,
    double_loop.EXPERIMENT, real_acfr.EXPERIMENT, real_victoria_park.EXPERIMENT)}

__all__ = ["EXPERIMENTS"]
