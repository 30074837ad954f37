"""The training, evaluation and recording CLIs as RL Zoo users expect them (short runs)."""

import json
import shlex
import subprocess
import sys

import numpy as np
import pytest

from tests.support import ROOT, SUBPROCESS_TIMEOUT, run_module

pytest.importorskip("stable_baselines3", reason="stable-baselines3 is not installed")



def cli(*args, timeout=SUBPROCESS_TIMEOUT):
    return run_module("uhs_lab", *args, timeout=timeout)


def test_hyperparameters_come_from_the_file_and_overrides():
    from agents.train import default_hyperparams, parse_overrides

    hp = default_hyperparams("ppo", "CarLikeSLAM-Explore-v0")
    assert hp["normalize"] is True and hp["env_kwargs"]["decision_period"] == 8
    assert parse_overrides(["learning_rate=1e-4", "policy_kwargs={net_arch: [64, 64]}"]) == {
        "learning_rate": 1e-4, "policy_kwargs": {"net_arch": [64, 64]}}
    with pytest.raises(ValueError, match="key=value"):
        parse_overrides(["learning_rate"])


@pytest.mark.integration
def test_train_saves_a_rerunnable_config_and_evaluate_reads_it(tmp_path):
    out = tmp_path / "run"
    r = cli("train", "--timesteps", "256", "--n-envs", "1", "--eval-freq", "10000", "--out",
            str(out), "--hyperparams", "n_steps=128", "batch_size=64", "n_epochs=1")
    assert r.returncode == 0, r.stderr
    cfg = json.loads((out / "config.json").read_text())
    assert cfg["normalize"] and (out / "vecnormalize.pkl").exists()
    assert cfg["algo_kwargs"]["n_steps"] == 128 and cfg["env_kwargs"]["decision_period"] == 8
    assert {"numpy", "gymnasium", "torch", "stable-baselines3", "uhs-gym"} <= set(
        cfg["versions"]) and "git_commit" in cfg
    # the recorded command reruns as written
    rerun = shlex.split(cfg["command"].replace(str(out), str(tmp_path / "again")))
    assert rerun[:3] == ["python", "-m", "agents.train"]
    r2 = subprocess.run([sys.executable, *rerun[1:]], capture_output=True, text=True,
                        cwd=ROOT, timeout=SUBPROCESS_TIMEOUT, check=False)
    assert r2.returncode == 0, r2.stderr
    again = json.loads((tmp_path / "again" / "config.json").read_text())
    assert again["algo_kwargs"] == cfg["algo_kwargs"] and again["env_kwargs"] == cfg[
        "env_kwargs"]
    assert "--eval-freq 10000" in cfg["command"] and again["eval_freq"] == 10000
    ev = cli("evaluate", str(out / "model.zip"), "--episodes", "2")
    assert ev.returncode == 0, ev.stderr
    assert "decision_period': 8" in ev.stdout and "| trained |" in ev.stdout
    assert "info" in ev.stdout.splitlines()[1]  # reward terms are columns


@pytest.mark.parametrize("args, message", [
    (["--env-kwargs", "{bad"], "--env-kwargs is not JSON"),
    (["--filter", "magic"], "filter must be one of"),
    (["--hyperparams", "bogus=1"], "unexpected keyword argument 'bogus'"),
    (["--hyperparams", "novalue"], "key=value"),
])
@pytest.mark.integration
def test_bad_training_arguments_are_one_line_errors_without_output(tmp_path, args, message):
    out = tmp_path / "never"
    r = cli("train", "--timesteps", "64", "--out", str(out), *args)
    assert r.returncode == 2 and message in r.stderr and "Traceback" not in r.stderr
    assert not out.exists()


@pytest.mark.integration
def test_record_writes_a_gif_of_the_belief(tmp_path):
    pytest.importorskip("imageio", reason="imageio is not installed (the 'video' extra)")
    import imageio.v2 as imageio

    out = tmp_path / "ep.gif"
    r = cli("record", "--baseline", "random", "--max-frames", "12", "--out", str(out))
    assert r.returncode == 0, r.stderr
    frames = imageio.mimread(out)
    assert len(frames) >= 2 and frames[0].shape[:2] == (320, 320)
    assert np.any(frames[0] != frames[-1])  # the car moved


@pytest.mark.integration
@pytest.mark.filterwarnings("ignore:rich is experimental")  # SB3's own progress bar
def test_progress_bar_and_resume(tmp_path):
    pytest.importorskip("rich", reason="rich is not installed (the 'rl' extra)")
    from agents.train import load_config, train

    small = dict(n_steps=64, batch_size=32, n_epochs=1)
    train("ppo", "CarLikeSLAM-Explore-v0", 64, out=tmp_path / "a", eval_freq=10**9,
          algo_kwargs=small, progress_bar=True, env_kwargs={"max_steps": 200})
    train("ppo", "CarLikeSLAM-Explore-v0", 64, out=tmp_path / "b", eval_freq=10**9,
          resume=tmp_path / "a" / "model.zip", env_kwargs={"max_steps": 200})
    cfg = load_config(tmp_path / "b" / "model.zip")
    assert cfg["resume"].endswith("model.zip") and "--resume" in cfg["command"]


def test_dummy_and_subprocess_vector_envs_train_the_same_model(tmp_path):
    """``--vec-env dummy`` (the tuner's, one core per trial) and ``subproc`` see the same
    episodes, so the same seed gives the same weights."""
    import torch

    from agents.train import train

    weights = {}
    for mode in ("dummy", "subproc"):
        model = train("ppo", "CarLikeSLAM-Explore-v0", timesteps=256, n_envs=2, seed=3,
                      out=tmp_path / mode, eval_freq=10_000, vec_env=mode,
                      algo_kwargs=dict(n_steps=64, batch_size=64, n_epochs=1))
        weights[mode] = [p.detach().clone() for p in model.policy.parameters()]
        assert json.loads((tmp_path / mode / "config.json").read_text())["vec_env"] == mode
    assert all(torch.equal(a, b) for a, b in zip(*weights.values(), strict=True))
    with pytest.raises(ValueError, match="vec_env must be one of"):
        train("ppo", "CarLikeSLAM-Explore-v0", timesteps=8, out=tmp_path / "x", vec_env="ray")
    assert not (tmp_path / "x").exists()
