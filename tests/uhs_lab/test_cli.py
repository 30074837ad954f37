"""The command line and the numbered examples run (at small size) and do what they say."""

import importlib.util
import json
import math
import re
import subprocess
import sys

import pytest

from tests.support import ROOT
from tests.support import run_module as run


@pytest.mark.integration
def test_cli_scenarios_lists_presets():
    out = run("uhs_lab", "scenarios")
    assert out.returncode == 0, out.stderr
    assert "corridor" in out.stdout and "1800" in out.stdout and "double_loop" in out.stdout


@pytest.mark.integration
def test_cli_demo_writes_png_and_summary(tmp_path):
    png = tmp_path / "demo.png"
    out = run("uhs_lab", "demo", "--scenario", "clusters", "--out", str(png), "--quiet")
    assert out.returncode == 0, out.stderr
    assert "route completed" in out.stdout and "18 landmarks mapped (0 spurious) of 18" in \
        out.stdout
    rmse = float(out.stdout.split("position RMSE ")[1].split(" m")[0])
    assert rmse < 1.0
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.integration
def test_bench_env_prints_steps_per_second():
    out = run("uhs_lab", "bench", "env", "--scenarios", "loop", "--steps", "500",
              "--repeats", "1")
    assert out.returncode == 0, out.stderr
    header, row = out.stdout.strip().splitlines()
    assert header.startswith("# uhs_lab.bench env") and "BLAS threads 1" in header
    name, landmarks, rate, unit = row.split()[1:]
    assert (name, landmarks, unit) == ("loop", "L=75", "steps/s")
    assert float(rate.replace(",", "")) > 0


@pytest.mark.integration
def test_bench_vector_prints_the_batched_rates_and_their_targets():
    out = run("uhs_lab", "bench", "vector", "--steps", "10", "--repeats", "1", timeout=300)
    assert out.returncode == 0, out.stderr
    lines = out.stdout.strip().splitlines()
    assert any(line.startswith("vec raw CarLikeSLAM-v0, B=256") and "x Pendulum-v1" in line
               and "[target >= 20 x" in line for line in lines), out.stdout
    assert any("B=64" in line and "decisions/s" in line and "[target >= 5000" in line
               for line in lines), out.stdout


@pytest.mark.integration
def test_bench_particles_prints_both_backends_and_the_targets():
    out = run("uhs_lab", "bench", "particles", "--particles", "50", "--steps", "10",
              "--repeats", "1", timeout=300)
    assert out.returncode == 0, out.stderr
    lines = out.stdout.strip().splitlines()
    for backend in ("numba", "numpy"):
        assert any(f" {backend} dense " in line and "us/particle/obs" in line
                   for line in lines), out.stdout
        assert any("dense_road" in line and f" {backend} " in line for line in lines)
    assert sum("[target" in line for line in lines) >= 4  # tree time, memory, road
    assert any("of which the map's copy at resampling" in line for line in lines)
    assert any(line.startswith("filters  floor: sqrt + atan2") for line in lines)
    assert "compiled kernels: first call in a new process" in lines[-1]


@pytest.mark.integration
def test_every_command_has_help_with_defaults():
    top = run("uhs_lab", "--help")
    assert top.returncode == 0 and top.stdout.startswith("usage: python -m uhs_lab")
    for cmd in ("scenarios", "demo", "experiment", "report", "bench", "train", "evaluate"):
        assert cmd in top.stdout
    demo = run("uhs_lab", "demo", "--help")
    assert "(default: ukf)" in demo.stdout and "(default: loop)" in demo.stdout
    train = run("uhs_lab", "train", "--help")
    assert train.returncode == 0, train.stderr
    assert train.stdout.startswith("usage: python -m uhs_lab train")
    assert "default: CarLikeSLAM-Explore-v0" in train.stdout
    evaluate = run("uhs_lab", "evaluate", "--help")
    assert evaluate.returncode == 0 and "(default: 1000)" in evaluate.stdout
    record = run("uhs_lab", "record", "--help")
    assert record.stdout.startswith("usage: python -m uhs_lab record")
    for page in (demo, train, evaluate, record):  # one default each, never "None"
        text = " ".join(page.stdout.split())
        assert "(default: None)" not in text, text
        assert not re.search(r"\(default: [^)]*\)\s*\(default:", text), text
    # the docstring's example commands keep their own lines
    assert "\n    python -m uhs_lab evaluate MODEL.zip" in evaluate.stdout


@pytest.mark.integration
def test_console_script_names_itself():
    import shutil

    exe = shutil.which("uhs-gym")
    assert exe is not None, "the package install (pip install -e .) provides uhs-gym"
    out = subprocess.run([exe, "--help"], capture_output=True, text=True, timeout=120,
                         check=False)
    assert out.returncode == 0 and out.stdout.startswith("usage: uhs-gym")


@pytest.mark.integration
def test_unknown_experiment_name_is_a_clear_error(tmp_path):
    out = run("uhs_lab", "experiment", "magic", "--out", str(tmp_path / "r"))
    assert out.returncode == 2 and "magic" in out.stderr and "loop_closing" in out.stderr
    assert not (tmp_path / "r").exists()
    out = run("uhs_lab", "demo", "--filter", "magic", "--out", str(tmp_path / "d.png"))
    assert out.returncode == 2 and "filter must be one of" in out.stderr
    assert "Traceback" not in out.stderr and not (tmp_path / "d.png").exists()


def load_example(name):
    spec = importlib.util.spec_from_file_location(name, ROOT / "examples" / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod  # dataclasses look their module up while the body runs
    spec.loader.exec_module(mod)
    return mod


def test_example_01(tmp_path):
    summary = load_example("01_drive_waypoints").main(
        ["--scenario", "clusters", "--out", str(tmp_path / "x.png")])
    assert summary["completed"] and summary["seen"] == summary["landmarks"]
    import pygame

    frame = pygame.surfarray.array3d(pygame.image.load(str(tmp_path / "x.png")))
    assert frame.ndim == 3 and frame.shape[2] == 3 and frame.std() > 0


@pytest.mark.integration
def test_example_02_small(tmp_path):
    import pytest

    pytest.importorskip("stable_baselines3", reason="stable-baselines3 is not installed")
    out = tmp_path / "ppo"
    results = load_example("02_train_ppo_explore").main(
        ["--timesteps", "1024", "--n-envs", "1", "--episodes", "1", "--eval-freq", "512",
         "--out", str(out), "--env-kwargs", '{"max_steps": 100}'])
    assert set(results) == {"PPO (trained)", "random", "lawnmower", "greedy_info", "frontier",
                            "loop_closer"}
    assert (out / "model.zip").exists() and (out / "evaluation.md").exists()
    assert (out / "learning_curve.png").exists()
    assert not (out / "checkpoints").exists()


def test_example_05_detection_probability_of_the_acfr_beacons():
    import numpy as np
    import pytest

    from uhs_gym import datasets

    try:
        datasets.data_root("acfr_car_park")
    except FileNotFoundError as exc:
        pytest.skip(f"ACFR data not found: {exc}")
    est = load_example("05_detection_probability").main(["--dataset", "acfr_car_park"])
    p = est["acfr_car_park"]
    # far below the 0.45 FastSLAM's default miss decrement assumes; none seen beyond 16 m
    assert 0.05 < p.overall < 0.45 and p.visible.sum() > 1000
    assert np.all(p.detected[p.edges[:-1] >= 16] == 0)


def test_example_06_refuses_a_configuration_that_is_not_a_hybrid_run():
    mod = load_example("06_fusion_consistency_vp")
    with pytest.raises(ValueError, match=r"labels .*uhs/nn/100.*got 'ekf/nn'"):
        mod.fusion_consistency("ekf/nn", 0)
    with pytest.raises(ValueError, match="seeds 0-29"):
        mod.fusion_consistency("uhs/nn/100", 30)


@pytest.mark.integration
def test_example_06_records_every_fusion_of_a_victoria_park_run():
    import numpy as np

    from uhs_gym import datasets

    try:
        datasets.data_root("victoria_park")
    except FileNotFoundError as exc:
        pytest.skip(f"Victoria Park data not found: {exc}")
    (s,) = load_example("06_fusion_consistency_vp").main(["--label", "uhs/nn/100",
                                                           "--seeds", "0"])
    # one fusion per submap over the whole run; joint NIS per dof near 1 (NN biases it low)
    assert len(s.times) > 500 and np.all(np.diff(s.times) > 0)
    assert 0.3 < s.nis.sum() / s.dof.sum() < 2.0
    assert 0 < s.inconsistent.mean() < 0.2 and s.rmse < 5.0


def test_example_07_map_check_against_samples_of_its_own_gaussian():
    """A map whose errors are drawn from its covariance (strongly correlated: a common
    shift of every landmark) scores NEES per dof 1, 95 % of the landmarks inside their
    2-sigma ellipse and a mean-offset NEES of 2 (its chi-square's mean), within Monte
    Carlo error; an overconfident covariance (halved) is caught by all three."""
    import numpy as np

    mod = load_example("07_double_loop_consistency")
    rng = np.random.default_rng(3)
    m = 12
    truth = rng.uniform(-50, 50, (m, 2))
    a = rng.normal(size=(2 * m, 2 * m)) * 0.05
    cov = a @ a.T + np.kron(np.ones((m, m)), np.diag([0.3, 0.2])) + 0.01 * np.eye(2 * m)
    chol = np.linalg.cholesky(cov)
    draws = [truth.ravel() + chol @ rng.standard_normal(2 * m) for _ in range(2000)]
    ok = [mod.map_check(0.0, x, cov, np.arange(m), truth) for x in draws]
    assert abs(np.mean([c.nees / c.dof for c in ok]) - 1.0) < 0.03
    assert abs(np.mean([c.inside_2sigma for c in ok]) - 0.95) < 0.015
    assert abs(np.mean([c.offset_nees for c in ok]) - 2.0) < 0.15
    bad = [mod.map_check(0.0, x, cov / 2, np.arange(m), truth) for x in draws]
    assert np.mean([c.nees / c.dof for c in bad]) > 1.8
    assert np.mean([c.inside_2sigma for c in bad]) < 0.85
    assert np.mean([c.offset_nees for c in bad]) > 3.5
    assert mod.map_check(0.0, np.zeros(0), np.zeros((0, 0)), np.zeros(0, int), truth) is None


def test_example_07_refuses_what_the_double_loop_does_not_run():
    mod = load_example("07_double_loop_consistency")
    with pytest.raises(ValueError, match=r"labels .*uhs/500.*got 'uhs/100'"):
        mod.double_loop_run("uhs/100", 0)
    with pytest.raises(ValueError, match="seeds 0-29"):
        mod.double_loop_run("ekf", 30)
    with pytest.raises(ValueError, match="as_filter must be"):
        mod.double_loop_run("ekf", 0, as_filter="hybrid")


def test_example_07_a_short_uhs_run_checks_each_submap():
    mod = load_example("07_double_loop_consistency")
    lines = mod.main(["--label", "uhs/500", "--seeds", "0", "--max-steps", "400"])
    assert lines[0].startswith("uhs/500: 1 seeds, 400 steps")
    assert any("submaps at fusion, lap 1: 2," in line for line in lines)
    assert any("inside 2 sigma" in line for line in lines)


def test_bench_late_map_times_identical_scans_pruned_and_unpruned(capsys):
    from uhs_lab.bench import bench_late_map

    (row,) = bench_late_map([20], 120, scans=1)
    out = capsys.readouterr().out
    assert row[0] == 20 and row[1] > 0 and row[2] > 0
    assert "estimates identical" in out and "landmarks mapped" in out


def test_example_08_worlds_and_the_steering_tail_against_the_mixture_density():
    """The worlds hold what they say (the same covariance as the mixture, the mixture on
    one side only); the share of steering errors beyond 30° matches the exponentially
    modified Gaussian's tail, P(G + E > t) = Q(t/s) + exp(s^2/(2b^2) - t/b) Phi(t/s - s/b)
    (weight 0.3, the other tail below 1e-15)."""
    import math

    import numpy as np
    from scipy.stats import norm

    mod = load_example("08_corridor_noise")
    mix = mod.world_noise("mixture")
    same = mod.world_noise("same_covariance")
    for key in ("motion_noise", "sensor_noise"):
        assert np.allclose(np.diag(same[key].cov), np.diag(mix[key].cov))
        assert np.allclose(same[key].mean, 0.0) and not np.allclose(mix[key].mean, 0.0)
    assert set(mod.world_noise("mixture_motion")) == {"motion_noise"}
    assert set(mod.world_noise("mixture_laser")) == {"sensor_noise"}
    assert mod.world_noise("default") == {}
    sym = mod.world_noise("mixture_symmetric")
    for key in ("motion_noise", "sensor_noise"):
        assert sym[key].symmetric and np.allclose(sym[key].mean, 0.0)
        assert np.array_equal(sym[key].exp_scale, mix[key].exp_scale)
        assert np.array_equal(sym[key].sigma, mix[key].sigma)
    with pytest.raises(ValueError, match="world must be one of"):
        mod.world_noise("loud")
    m = mix["motion_noise"]
    s, b, w = float(m.sigma[1]), float(m.exp_scale[1]), float(m.weight)
    t = math.radians(30.0) + float(m.mean[1])
    emg_tail = norm.sf(t / s) + math.exp(s * s / (2 * b * b) - t / b) * norm.cdf(t / s - s / b)
    gauss_tails = norm.sf(t / s) + norm.cdf((float(m.mean[1]) - math.radians(30.0)) / s)
    expected = (1 - w) * gauss_tails + w * emg_tail
    assert mod.steering_outlier_share(n=400_000) == pytest.approx(expected, rel=0.05)


def test_example_08_refuses_what_the_corridor_does_not_run_and_runs_a_short_replay():
    mod = load_example("08_corridor_noise")
    with pytest.raises(ValueError, match=r"labels .*known/ekf.*got 'known/ukf'"):
        mod.corridor_run("known/ukf", 0, "mixture", 100)
    with pytest.raises(ValueError, match="seeds 0-9"):
        mod.corridor_run("known/ekf", 10, "mixture", 100)
    with pytest.raises(ValueError, match="steps must be"):
        mod.corridor_run("known/ekf", 0, "mixture", 1)
    with pytest.raises(ValueError, match=r"does not take option\(s\) \['bogus'\]"):
        mod.corridor_run("known/ekf", 0, "mixture", 50, filter_options={"bogus": 1})
    for bad in ("[1]", "{submap"):
        with pytest.raises(SystemExit):
            mod.main(["--filter-options", bad])
    with pytest.raises(ValueError, match="n_particles applies to particle filters"):
        mod.corridor_run("known/ekf", 0, "mixture", 50, n_particles=10)
    with pytest.raises(ValueError, match="n_particles must be an integer >= 1, got 0"):
        mod.corridor_run("known/hybrid/100", 0, "mixture", 50, n_particles=0)
    lines = mod.main(["--label", "known/ekf", "--seeds", "0", "--steps", "300",
                      "--worlds", "mixture", "default"])
    assert lines[0].startswith("known/ekf: 1 seeds, first 300 steps")
    assert lines[3].startswith("mixture ") and lines[4].startswith("default ")
    assert "fusion rejected" not in lines[2]  # not a hybrid
    assert "median ESS" not in lines[2]  # not a particle filter
    # a hybrid's run reports its fusion gate's refusals as a share of the submaps' pairs
    run = mod.corridor_run("known/hybrid/100", 0, "mixture", 400, n_particles=10)
    assert 0.0 <= run.fusion_rejected <= 1.0 and run.pose_nees > 0
    assert 1.0 <= run.submap_steps <= 400.0 and math.isnan(run.median_ess)
    fs = mod.corridor_run("known/fastslam1/100", 0, "mixture", 200, n_particles=10)
    assert 1.0 <= fs.median_ess <= 10.0 and math.isnan(fs.submap_steps)
    assert "10 particles" in mod.summarise("known/hybrid/100", [run], n_particles=10)[0]


def test_example_08_prior_offset_rotates_ekf_slam_exactly_about_the_start():
    """The map's rotation about the start is unobservable: EKF-SLAM started with its prior
    heading ``d`` off returns, step by step, its unrotated estimate rotated by ``d`` about
    the start pose (every measurement is relative), while the truth is unchanged."""
    import math

    import numpy as np

    from uhs_lab import make_slam_env, run_episode

    mod = load_example("08_corridor_noise")
    spec = next(s for s in mod.EXPERIMENTS["nearby_landmarks"].specs(1, "full")
                if s.label == "known/ekf")
    kwargs = {k: v for k, v in spec.env_kwargs.items()
              if k not in ("motion_noise", "sensor_noise")}

    def replay(offset):
        env = make_slam_env(spec.scenario, filter=spec.filter,
                            scenario_kwargs=spec.scenario_kwargs,
                            filter_options=dict(spec.filter_options), info_joint_cov=False,
                            **kwargs, **mod.world_noise("mixture"))
        f = env.get_wrapper_attr("filter")
        starts = []
        reset = f.reset

        def recording_reset(pose0, cov0=None, seed=None):  # the pose the filter starts at
            starts.append(np.array(pose0))
            reset(pose0, cov0, seed=seed)

        f.reset = recording_reset
        if offset:
            mod._offset_prior(f, offset)
        steps = run_episode(env, seed=0, max_steps=200).steps
        env.close()
        return steps, starts[0]

    d = 0.05
    base, start = replay(0.0)
    rotated, start_rotated = replay(d)
    assert np.array_equal(base["true_pose"], rotated["true_pose"])
    assert np.allclose(start_rotated, start + [0.0, 0.0, d])
    c, s = math.cos(d), math.sin(d)
    expected_xy = (base["est_pose"][:, :2] - start[:2]) @ np.array([[c, s], [-s, c]]) + start[:2]
    assert np.allclose(rotated["est_pose"][:, :2], expected_xy, atol=1e-9)
    dphi = np.remainder(rotated["est_pose"][:, 2] - base["est_pose"][:, 2] - d + np.pi,
                        2 * np.pi) - np.pi
    assert np.abs(dphi).max() < 1e-9
    assert not np.allclose(rotated["est_pose"], base["est_pose"], atol=1e-3)  # it moved
    with pytest.raises(ValueError, match="prior_heading_offset must be finite"):
        mod.corridor_run("known/ekf", 0, "mixture", 100, float("nan"))


def test_example_08_stored_runs_summarises_the_traces_it_finds(tmp_path):
    """Heading error at step 10,000, median and 95th-percentile change after it, median
    ESS: computed from a stored trace whose values are known."""
    import numpy as np

    from uhs_lab.experiments.store import ResultsStore

    mod = load_example("08_corridor_noise")
    store = ResultsStore(tmp_path)
    err = np.radians(np.r_[np.zeros(10_000), np.full(2_001, 5.0)])
    err[-100:] = np.radians(8.0)  # the last 100 of 2,001 steps after: under 5 %
    ess = np.r_[np.full(6_001, 40.0), np.full(6_000, 60.0)]
    row = {"key": "k", "experiment": "nearby_landmarks", "label": "known/fastslam2/100",
           "seed": 3, "status": "ok", "position_rmse": 1.5}
    store.save("k", row, {"orientation_error": err, "ess": ess})
    store.save("k2", dict(row, key="k2", seed=4))  # no traces: not read
    store.save("k3", dict(row, key="k3", experiment="loop_size"), {"orientation_error": err})
    lines = mod.stored_rotation(str(tmp_path))
    assert lines[0].endswith(": 1")
    label, seed, at, median, change, ess_med, rmse = lines[2].split()
    assert (label, seed) == ("known/fastslam2/100", "3")
    assert float(at) == 5.0 and float(median) == 5.0 and float(change) == 0.0
    assert float(ess_med) == 40.0 and float(rmse) == 1.5
    with pytest.raises(ValueError, match="folder must be a results folder"):
        mod.stored_rotation(str(tmp_path / "absent"))
    assert not (tmp_path / "absent").exists()


def test_evaluate_writes_strict_json_and_names_reward_terms_apart():
    from uhs_lab.evaluate import _json_safe, format_table

    results = {"trained": {"return": (5.0, float("nan")), "term_return": (1.0, 0.5),
                           "mapped": (3.0, float("inf"))}}
    text = json.dumps(_json_safe(results), allow_nan=False)  # raises on NaN
    assert json.loads(text)["trained"]["return"] == [5.0, None]
    header = format_table(results).splitlines()[0]
    assert "| return |" in header and "| return term |" in header


def test_the_progress_bar_ends_full_when_the_route_is_done(capsys):
    from uhs_lab import make_slam_env, run_episode

    rec = run_episode(make_slam_env("clusters", filter="ekf"), seed=0, progress=True)
    assert rec.summary["completed"]
    last = capsys.readouterr().err.replace("\r", "\n").strip().splitlines()[-1]
    assert "100%" in last and f"{rec.summary['steps']}/{rec.summary['steps']}" in last
