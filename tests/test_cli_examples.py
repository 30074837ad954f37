"""The command line and the numbered examples run (at small size) and do what they say."""

import importlib.util
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def run(*args):
    return subprocess.run([sys.executable, "-m", *args], capture_output=True, text=True,
                          cwd=ROOT, timeout=300, check=False)


def test_cli_scenarios_lists_presets():
    out = run("uhs_gym", "scenarios")
    assert out.returncode == 0, out.stderr
    assert "corridor" in out.stdout and "1800" in out.stdout and "double_loop" in out.stdout


def test_cli_demo_writes_png_and_summary(tmp_path):
    png = tmp_path / "demo.png"
    out = run("uhs_gym", "demo", "--scenario", "clusters", "--out", str(png), "--quiet")
    assert out.returncode == 0, out.stderr
    assert "route completed" in out.stdout and "18 landmarks mapped (0 spurious) of 18" in \
        out.stdout
    rmse = float(out.stdout.split("position RMSE ")[1].split(" m")[0])
    assert rmse < 1.0
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_bench_env_prints_steps_per_second():
    out = run("uhs_gym.bench", "env", "--scenarios", "loop", "--steps", "500", "--repeats", "1")
    assert out.returncode == 0, out.stderr
    rate = float(out.stdout.split()[-2].replace(",", ""))
    assert rate > 0


def load_example(name):
    spec = importlib.util.spec_from_file_location(name, ROOT / "examples" / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_example_01(tmp_path):
    summary = load_example("01_drive_waypoints").main(
        ["--scenario", "clusters", "--out", str(tmp_path / "x.png")])
    assert summary["completed"] and summary["seen"] == summary["landmarks"]
    import pygame

    frame = pygame.surfarray.array3d(pygame.image.load(str(tmp_path / "x.png")))
    assert frame.ndim == 3 and frame.shape[2] == 3 and frame.std() > 0


def test_example_02_small(tmp_path):
    import pytest

    pytest.importorskip("stable_baselines3", reason="stable-baselines3 is not installed")
    out = tmp_path / "ppo"
    results = load_example("02_train_ppo_explore").main(
        ["--timesteps", "1024", "--n-envs", "1", "--episodes", "1", "--eval-freq", "512",
         "--out", str(out), "--env-kwargs", '{"max_steps": 100}'])
    assert set(results) == {"PPO (trained)", "random", "lawnmower", "greedy_info", "frontier"}
    assert (out / "model.zip").exists() and (out / "evaluation.md").exists()
    assert (out / "learning_curve.png").exists()
    assert not (out / "checkpoints").exists()
