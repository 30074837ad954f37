"""Typed run settings: what a RunSpec refuses, the legacy dict its key comes from, and the
labels of Config."""

from __future__ import annotations

import hashlib
import json
import math

import numpy as np
import pytest

from uhs_gym.models.noise import Mixture
from uhs_lab.experiments.labels import Config, label_matches
from uhs_lab.experiments.spec import NoiseSpec, Replay, RunSpec

MIX = NoiseSpec("mixture", (0.3, math.radians(3.0)), weight=0.3,
                exp_scale=(0.9, math.radians(9.0)))


def _legacy_key(d: dict) -> str:
    return hashlib.sha1(json.dumps(d, sort_keys=True, default=str).encode()).hexdigest()[:16]


def test_the_key_is_the_untyped_specs_hash():
    """The key of a typed spec is that of the untyped spec the stored runs were keyed by:
    noise models and ``matched`` inside the option dicts, tags and the replay as params."""
    spec = RunSpec(experiment="e", label="uhs/mixture/true", filter="uhs", seed=3,
                   scenario="loop", motion_noise=MIX, matched="true", n_particles=100,
                   env_kwargs={"expose_ids": False}, tags={"noise": "mixture"})
    untyped = {"experiment": "e", "label": "uhs/mixture/true", "scenario": "loop",
               "filter": "uhs", "seed": 3, "scenario_kwargs": {},
               "env_kwargs": {"expose_ids": False, "motion_noise": {
                   "kind": "mixture", "sigma": [0.3, math.radians(3.0)], "weight": 0.3,
                   "exp_scale": [0.9, math.radians(9.0)]}},
               "filter_options": {"matched": "true"}, "n_particles": 100, "max_steps": None,
               "params": {"noise": "mixture"}}
    assert spec.key() == _legacy_key(untyped)
    replay = RunSpec(experiment="r", label="ekf/nn", filter="ekf", seed=0,
                     replay=Replay("victoria_park", ids="unknown", max_range=30.0))
    assert replay.identity()["scenario"] == "dataset:victoria_park"
    assert replay.legacy_dict()["params"] == {"association": "unknown", "max_range": 30.0,
                                              "duration": None}
    small = RunSpec(experiment="e", label="ekf", filter="ekf", seed=0, scenario="loop",
                    scale="small")
    assert small.identity()["scale"] == "small"


def test_a_noise_spec_builds_its_model_and_refuses_what_does_not_apply():
    model = MIX.build()
    assert isinstance(model, Mixture)
    np.testing.assert_allclose(model.sigma, [0.3, math.radians(3.0)])
    assert NoiseSpec.from_dict(MIX.as_dict()) == MIX
    with pytest.raises(ValueError, match="kind must be one of"):
        NoiseSpec("laplace", (1.0,))
    with pytest.raises(ValueError, match="dof do not apply to kind='mixture'"):
        NoiseSpec("mixture", (1.0, 1.0), weight=0.2, exp_scale=(1.0, 1.0), dof=3.0)
    with pytest.raises(ValueError, match="sigma must hold finite numbers"):
        NoiseSpec("gaussian", (float("nan"), 1.0))
    with pytest.raises(ValueError, match="noise spec keys"):
        NoiseSpec.from_dict({"kind": "gaussian", "sigma": [1.0, 1.0], "scale": 2})


@pytest.mark.parametrize("kwargs, message", [
    ({}, "exactly one of scenario"),
    ({"scenario": "loop", "replay": Replay("acfr_car_park")}, "exactly one of scenario"),
    ({"scenario": "loop", "matched": "yes"}, "matched must be one of"),
    ({"scenario": "loop", "scale": "huge"}, "scale must be one of"),
    ({"scenario": "loop", "filter_options": {"matched": "true"}}, "RunSpec\\(matched"),
    ({"scenario": "loop", "env_kwargs": {"motion_noise": MIX.as_dict()}}, "NoiseSpec"),
    ({"scenario": "loop", "tags": {"seed": 1}}, "tags \\['seed'\\]"),
    ({"replay": Replay("acfr_car_park"), "tags": {"association": "x"}}, "tags"),
    ({"replay": Replay("acfr_car_park"), "max_steps": 10}, "a replay takes no"),
])
def test_a_run_spec_refuses_contradictions(kwargs, message):
    with pytest.raises(ValueError, match=message):
        RunSpec(experiment="e", label="x", filter="ekf", seed=0, **kwargs)


@pytest.mark.parametrize("kwargs, message", [
    ({"ids": "some"}, "ids must be one of"), ({"odometry": "fitted"}, "odometry must be"),
    ({"max_range": -1.0}, "max_range"), ({"duration": float("inf")}, "duration")])
def test_a_replay_refuses_bad_settings(kwargs, message):
    with pytest.raises(ValueError, match=message):
        Replay("acfr_car_park", **kwargs)


def test_config_makes_labels_and_refuses_bad_parts():
    c = Config("fastslam1", 1000, group="known")
    assert c.label == str(c) == "known/fastslam1/1000"
    assert Config("uhs", 100, setting="nn", variant="fastslam1-local").label == \
        "uhs/nn/100/fastslam1-local"
    assert label_matches(c.label, Config("fastslam1", group="known").label)
    for bad in ({"group": "a/b"}, {"setting": ("",)}, {"count": 0}, {"count": True}):
        with pytest.raises(ValueError):
            Config("ekf", **bad)
