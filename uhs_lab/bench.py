"""Benchmarks that print figures: ``python -m uhs_lab bench WHAT`` (env, filters, particles,
rl, soak, association).

Timings, not assertions: run on an idle machine. The benchmark measures one core: it
re-executes itself with ``OPENBLAS_NUM_THREADS=1`` (and OMP/MKL) unless
``--threads`` says otherwise, because multi-threaded BLAS on the small matrices of a
SLAM step costs more in synchronisation than it gains.
"""

from __future__ import annotations

import math
import os
import sys
import time

import gymnasium as gym
import numpy as np

from filters import EKFSLAM, UKFSLAM, FastSLAM1, FastSLAM2, HybridSLAM, UnscentedHybridSLAM
from uhs_gym import commandline
from uhs_gym.models import VehicleParams, motion, observe
from uhs_lab.episode import run_episode
from uhs_lab.rl_bench import THREAD_VARS, bench_rl, bench_vector
from uhs_lab.slam_env import make_slam_env
from uhs_lab.soak import SOAK_FILTERS, bench_soak


def bench_env(scenarios: list[str], steps: int, repeats: int) -> list[tuple[str, float]]:
    """Raw env steps/s through ``gym.make`` (default wrappers on, no rendering) with a
    constant action; the best of ``repeats`` runs is reported."""
    rows = []
    for name in scenarios:
        env = gym.make("CarLikeSLAM-v0", scenario=name)
        action = np.array([-0.2, 0.05], dtype=np.float32)
        best = 0.0
        for rep in range(repeats):
            env.reset(seed=rep)
            t0 = time.perf_counter()
            for _ in range(steps):
                _, _, terminated, truncated, _ = env.step(action)
                if terminated or truncated:
                    env.reset()
            best = max(best, steps / (time.perf_counter() - t0))
        n_lm = env.unwrapped.n_landmarks
        env.close()
        rows.append((name, best))
        print(f"env  {name:<12} L={n_lm:<5d} {best:>10,.0f} steps/s", flush=True)
    return rows


def _mapped_filter(cls, n_landmarks: int, rng: np.random.Generator, **options):
    f = cls(**options)
    f.reset(np.zeros(3), np.diag([0.01, 0.01, 1e-3]), seed=0)
    lms = rng.uniform(-60, 60, (n_landmarks, 2))
    z = observe(np.zeros(3), lms)
    for start in range(0, n_landmarks, 50):  # map them in a few scans
        f.update(z[start: start + 50], np.arange(start, min(start + 50, n_landmarks)))
    if hasattr(f, "fuse"):  # hybrid filters: move the map into the global filter
        f.fuse()
    return f, lms


def time_filter_step(cls, n_landmarks: int, n_obs: int = 5, steps: int = 200,
                     repeats: int = 3, window: int | None = None,
                     resampling: dict | None = None, **options) -> float:
    """Best-of-``repeats`` seconds per ``predict`` + ``update`` with ``n_obs`` known
    observations of already-mapped landmarks, with ``n_landmarks`` in the map.
    ``window``: observe only a window of that many landmarks that slides by one every
    few steps (what a robot sees while it drives), instead of any landmark.
    ``resampling``: a dict given the best repeat's seconds per step spent resampling the
    landmark store (``"seconds"``) and the share of steps that resampled (``"share"``),
    for a particle filter.

    The observations are made before the clock starts, from a true pose driven by the
    same controls, so only the filter is timed."""
    best = np.inf
    u = np.array([1.0, 0.05])
    dt = 0.025
    vehicle = VehicleParams()
    for rep in range(repeats):
        rng = np.random.default_rng(rep)
        f, lms = _mapped_filter(cls, n_landmarks, rng, **options)
        if window is None:
            ids_all = rng.integers(0, n_landmarks, (steps, n_obs))
        else:
            start = (np.arange(steps) // 4)[:, None]
            ids_all = (start + rng.integers(0, window, (steps, n_obs))) % n_landmarks
        noise = rng.normal(0, [0.05, 0.005], (steps, n_obs, 2))
        pose = np.zeros(3)
        scans = []
        for k in range(steps):
            pose = motion(pose, u, dt, vehicle)
            ids = np.unique(ids_all[k])
            scans.append((observe(pose, lms[ids]) + noise[k, : len(ids)], ids))
        spent = _time_store_resampling(f) if resampling is not None else None
        t0 = time.perf_counter()
        for z, ids in scans:
            f.predict(u, dt)
            f.update(z, ids)
        t = (time.perf_counter() - t0) / steps
        if t < best and spent is not None:
            resampling["seconds"], resampling["share"] = spent[0] / steps, spent[1] / steps
        best = min(best, t)
    return best


def _time_store_resampling(f) -> list:
    """Wrap ``f.store.resample`` (this instance only) to add its seconds and calls to the
    returned ``[seconds, calls]``."""
    spent = [0.0, 0]
    inner = f.store.resample

    def timed(idx):
        t0 = time.perf_counter()
        inner(idx)
        spent[0] += time.perf_counter() - t0
        spent[1] += 1

    f.store.resample = timed
    return spent


def bench_filters(sizes: list[int], steps: int, repeats: int) -> list[tuple[str, int, float]]:
    """Time per step (predict + update of a 5-observation scan) vs mapped landmarks."""
    rows = []
    for name, cls, opts in (("EKF-SLAM", EKFSLAM, {}),
                            ("UKF-SLAM (merwe)", UKFSLAM, {}),
                            ("UKF-SLAM (cdkf)", UKFSLAM, {"sigma_points": "cdkf"})):
        times = {}
        for m in sizes:
            t = time_filter_step(cls, m, steps=steps, repeats=repeats, **opts)
            times[m] = t
            rows.append((name, m, t))
            print(f"filters  {name:<18} M={m:<5d} {1e3 * t:8.3f} ms/step", flush=True)
        if 100 in times and 400 in times:
            print(f"filters  {name:<18} t(M=400)/t(M=100) = {times[400] / times[100]:.1f}",
                  flush=True)
    return rows


def bench_new_landmarks(k: int = 2000, repeats: int = 3) -> dict[str, float]:
    """One update that maps ``k`` new landmarks at once: EKF vs UKF-SLAM (target: UKF
    within 3x of EKF; the UKF transforms each new landmark with its own 11 points)."""
    rng = np.random.default_rng(0)
    lms = rng.uniform(-80, 80, (k, 2))
    z = observe(np.zeros(3), lms)
    out = {}
    for name, cls, opts in (("EKF-SLAM", EKFSLAM, {}), ("UKF-SLAM (merwe)", UKFSLAM, {}),
                            ("UKF-SLAM (cdkf)", UKFSLAM, {"sigma_points": "cdkf"})):
        best = math.inf
        for _ in range(repeats):
            f = cls(**opts)
            f.reset(np.zeros(3), np.diag([0.01, 0.01, 1e-3]), seed=0)
            t0 = time.perf_counter()
            f.update(z, np.arange(k))
            best = min(best, time.perf_counter() - t0)
        out[name] = best
        ratio = best / out["EKF-SLAM"]
        print(f"filters  {name:<18} one update adding {k} landmarks {best:7.3f} s "
              f"({ratio:.2f}x EKF, target <= 3)", flush=True)
    return out


#: particle-core targets of issue #44 on this 2-core machine (M = 200, K = 5 known ids,
#: N = 1000): us per particle-observation, compiled backend
PARTICLE_TARGETS = {"FastSLAM1": 0.05, "FastSLAM2": 0.15}
TREE_VS_DENSE_TARGET = 1.3
TREE_MEMORY_TARGET = 0.5
UHS_STEP_TARGET_MS = 1.2
UHS_LAP_TARGET_S = 4.0
FS2_5000_TARGET_MS = 4.0
BACKENDS = ("numba", "numpy")


def _target_text(value: float, target: float | None, unit: str) -> str:
    if target is None:
        return ""
    return f"  [target <= {target:g} {unit}: {'met' if value <= target else 'NOT met'}]"


def transcendental_floor_us(n: int = 5000, repeats: int = 200) -> float:
    """Microseconds per particle-observation that the known-id update's transcendental
    functions alone cost on this machine: one ``sqrt``, ``atan2``, angle wrap and
    ``log`` each, compiled with IEEE arithmetic (as the kernels are), best of
    ``repeats`` passes over ``n`` elements — a floor under
    :data:`PARTICLE_TARGETS`' figures that no reordering of the kernels removes."""
    import numba

    from filters.kernels import wrap

    @numba.njit(fastmath=False)
    def terms(dx, dy, h, out):
        for i in range(dx.shape[0]):
            q = dx[i] * dx[i] + dy[i] * dy[i]
            out[i] = math.sqrt(q) + wrap(0.3 - math.atan2(dy[i], dx[i]) + h[i]) + math.log(q)

    rng = np.random.default_rng(0)
    dx, dy, h = rng.normal(3.0, 1.0, n), rng.normal(size=n), rng.normal(size=n)
    out = np.empty(n)
    terms(dx, dy, h, out)
    best = math.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        terms(dx, dy, h, out)
        best = min(best, time.perf_counter() - t0)
    return 1e6 * best / n


def kernel_compile_seconds() -> tuple[float, float]:
    """Seconds a new process takes to run a few ML and known-id steps of FastSLAM 1.0
    and 2.0 on the compiled backend, with an empty numba cache (every kernel compiled)
    and then with the cache it left (``cache=True``: loaded, not compiled)."""
    import subprocess
    import tempfile

    code = ("import time; t = time.perf_counter(); from uhs_lab.bench import warm_kernels; "
            "warm_kernels(); print(time.perf_counter() - t)")
    out = []
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache)
        for _ in range(2):
            res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                                 env=env, check=True)
            out.append(float(res.stdout.strip().splitlines()[-1]))
    return out[0], out[1]


def warm_kernels() -> None:
    """Run every compiled kernel once (a few steps of FastSLAM 1.0 / 2.0, known ids and
    ML association with existence, on the dense store)."""
    rng = np.random.default_rng(0)
    lms = rng.uniform(-20, 20, (30, 2))
    for cls in (FastSLAM1, FastSLAM2):
        for association in ("known", "ml"):
            f = cls(n_particles=20, association=association, max_range=40.0)
            f.reset(np.zeros(3), seed=0)
            for _ in range(3):
                f.predict(np.array([1.0, 0.1]), 0.1)
                z = observe(f.belief().pose_mean, lms)
                f.update(z, np.arange(len(lms)) if association == "known" else None)


def bench_particles(particles: list[int], n_landmarks: int, steps: int,
                    repeats: int) -> None:
    """FastSLAM rows, both backends side by side: time per step with 5 known
    observations and the per-particle cost per observation, next to the targets; the
    tree store against the dense one (time at M = 200, memory at M = 5000); FastSLAM 2.0
    with 5000 particles on ``dense_road``; the kernels' first-call compile time."""
    for cls in (FastSLAM1, FastSLAM2):
        for n in particles:
            times, resampled = {}, {}
            for backend in BACKENDS:
                for store in ("dense", "tree"):
                    resampled[backend, store] = {}
                    times[backend, store] = time_filter_step(
                        cls, n_landmarks, steps=steps, repeats=repeats, n_particles=n,
                        store=store, backend=backend, resampling=resampled[backend, store])
            for backend in BACKENDS:
                t = times[backend, "dense"]
                us = 1e6 * t / (5 * n)
                note = _target_text(us, PARTICLE_TARGETS[cls.__name__], "us") \
                    if backend == "numba" and n == 1000 else ""
                ratio = t / times["numba", "dense"]
                print(f"filters  {cls.__name__:<10} N={n:<5d} M={n_landmarks:<4d} {backend:<5} "
                      f"dense {1e3 * t:7.3f} ms/step {us:6.3f} us/particle/obs "
                      f"({ratio:.2f}x numba){note}", flush=True)
                r = resampled[backend, "dense"]
                print(f"filters  {cls.__name__:<10} N={n:<5d} M={n_landmarks:<4d} {backend:<5} "
                      f"dense   of which the map's copy at resampling "
                      f"{1e6 * r['seconds'] / (5 * n):6.3f} us/particle/obs "
                      f"({100 * r['share']:.0f} % of the steps resampled)", flush=True)
            for backend in BACKENDS:
                ratio = times[backend, "tree"] / times[backend, "dense"]
                note = _target_text(ratio, TREE_VS_DENSE_TARGET, "x dense") \
                    if backend == "numba" else ""
                print(f"filters  {cls.__name__:<10} N={n:<5d} M={n_landmarks:<4d} {backend:<5} "
                      f"tree  {1e3 * times[backend, 'tree']:7.3f} ms/step "
                      f"{ratio:.2f}x dense{note}", flush=True)
    memory = {}
    for store in ("dense", "tree"):
        rng = np.random.default_rng(0)
        f, lms = _mapped_filter(FastSLAM1, 5000, rng, n_particles=100, store=store,
                                resample_threshold=1.0)  # resample after every scan
        t0 = time.perf_counter()
        for _ in range(100):
            f.predict(np.array([1.0, 0.0]), 0.05)
            ids = rng.choice(5000, 5, replace=False)
            f.update(observe(f.belief().pose_mean, lms[ids]), ids)
        t = (time.perf_counter() - t0) / 100
        if store == "tree":
            f.store.collect()
        memory[store] = f.store.nbytes()
        note = ""
        if store == "tree":
            ratio = memory["tree"] / memory["dense"]
            note = f", {ratio:.2f}x dense" + _target_text(ratio, TREE_MEMORY_TARGET, "x dense")
        print(f"filters  FastSLAM1  N=100   M=5000 {store:<5} {1e3 * t:8.3f} ms/step with "
              f"resampling, landmark memory {memory[store] / 2**20:7.2f} MiB after "
              f"{f.resample_count} resamplings{note}", flush=True)
    steps_road = 200
    for backend in BACKENDS:
        env = make_slam_env("dense_road", filter="fastslam2", n_particles=5000,
                            filter_options={"backend": backend})
        run_episode(env, seed=0, max_steps=10)  # compiled and warm
        t0 = time.perf_counter()
        run_episode(env, seed=0, max_steps=steps_road)
        ms = 1e3 * (time.perf_counter() - t0) / steps_road
        env.close()
        note = _target_text(ms, FS2_5000_TARGET_MS, "ms") if backend == "numba" else ""
        print(f"filters  FastSLAM2  N=5000 dense_road {backend:<5} {ms:8.2f} ms/step (env + "
              f"filter + belief, {steps_road} steps){note}", flush=True)
    print(f"filters  floor: sqrt + atan2 + wrap + log alone {transcendental_floor_us():.3f} "
          f"us/particle/obs (compiled, IEEE)", flush=True)
    cold, warm = kernel_compile_seconds()
    print(f"filters  compiled kernels: first call in a new process {cold:.1f} s with an empty "
          f"numba cache, {warm:.1f} s with the cache it left", flush=True)


def bench_association(particles: list[int], steps: int) -> list[tuple[str, int, float, float]]:
    """FastSLAM's ML association on the thesis' corridor (§5.1.2: 1,800 landmarks, a
    100-m laser, the run's first ``steps`` steps, env + filter + belief): ms per step with
    the exact pruning and without it (``prune_association=False``, every active slot in
    reach evaluated), side by side, and the runs' final estimates compared bit for bit."""
    from filters.fastslam import FastSLAM

    rows = []
    for name in ("fastslam1", "fastslam2"):
        for n in particles:
            est, ms = {}, {}
            for prune in (True, False):
                FastSLAM.prune_association = prune
                try:
                    env = make_slam_env("corridor", filter=name, n_particles=n,
                                        expose_ids=False, scenario_kwargs={"n_landmarks": 1800},
                                        filter_options={"association": "ml"})
                    t0 = time.perf_counter()
                    res = run_episode(env, seed=0, max_steps=steps)
                    ms[prune] = 1e3 * (time.perf_counter() - t0) / steps
                    est[prune] = res.steps["est_pose"]
                    env.close()
                finally:
                    FastSLAM.prune_association = True
            same = np.array_equal(est[True], est[False])
            print(f"association  {name}  N={n:<5} corridor, {steps} steps: "
                  f"{ms[True]:8.2f} ms/step pruned, {ms[False]:8.2f} unpruned "
                  f"({ms[False] / ms[True]:.2f}x); estimates {'identical' if same else 'DIFFER'}",
                  flush=True)
            rows.append((name, n, ms[True], ms[False]))
    return rows


def _road_scan(filt, pose: np.ndarray, truth: np.ndarray, rng: np.random.Generator) -> None:
    """One scan of the landmarks ``truth (L, 2)`` up to 100 m ahead of ``pose``, with a
    0.1 m / 1° laser's noise."""
    seen = truth[(truth[:, 0] > pose[0]) & (truth[:, 0] < pose[0] + 100.0)]
    filt.update(observe(pose, seen) + rng.normal(0, [0.1, math.radians(1.0)], (len(seen), 2)))


def bench_late_map(particles: list[int], landmarks: int, scans: int = 3
                   ) -> list[tuple[int, float, float]]:
    """FastSLAM 1.0's ML scan late on a long road: the filter drives straight between two
    rows of landmarks 5 m apart (a 100-m 180° laser, a scan every 20 m, about 40
    detections) until its map holds ``landmarks`` slots, most of them behind it; then
    ``scans`` more scans are timed from copies of that state with the pruning (the
    candidate columns, the range bound, the slot bounds) and without it, side by side,
    and their estimates compared. ms per scan."""
    import copy

    rows = []
    for n in particles:
        rng = np.random.default_rng(0)
        f = FastSLAM1(n_particles=n, association="ml", max_range=100.0, fov_deg=180.0,
                      motion_noise_cov=np.diag([0.05**2, math.radians(0.5) ** 2]),
                      sensor_noise_cov=np.diag([0.1**2, math.radians(1.0) ** 2]))
        f.reset(np.zeros(3), seed=0)
        xs = np.arange(landmarks // 2 + 40) * 5.0 + 2.5
        truth = np.concatenate([np.stack([xs, np.full_like(xs, 6.0)], 1),
                                np.stack([xs, np.full_like(xs, -6.0)], 1)])
        pose = np.zeros(3)
        t0 = time.perf_counter()
        while f.n_slots < landmarks:
            if pose[0] > xs[-1]:
                raise RuntimeError(f"the road ended with {f.n_slots} slots mapped, "
                                   f"fewer than {landmarks}")
            for _ in range(4):  # 20 m at 10 m/s
                f.predict([10.0, 0.0], 0.5)
                pose = pose + np.array([5.0, 0.0, 0.0])
            _road_scan(f, pose, truth, rng)
        build = time.perf_counter() - t0
        ms, est = {}, {}
        for prune in (True, False):
            g = copy.deepcopy(f)
            g.prune_association = prune  # this copy only (the class default stays)
            rng = np.random.default_rng(1)
            t0 = time.perf_counter()
            p = pose.copy()
            for _ in range(scans):
                for _ in range(4):
                    g.predict([10.0, 0.0], 0.5)
                p = p + np.array([20.0, 0.0, 0.0])
                _road_scan(g, p, truth, rng)
            ms[prune] = 1e3 * (time.perf_counter() - t0) / scans
            est[prune] = g.belief().landmark_means
        same = np.array_equal(est[True], est[False])
        print(f"association  fastslam1  N={n:<5} late map ({f.n_slots} slots, "
              f"{f.belief().n_landmarks} landmarks mapped in {build:.0f} s): "
              f"{ms[True]:8.1f} ms/scan pruned, {ms[False]:8.1f} unpruned "
              f"({ms[False] / ms[True]:.1f}x); estimates "
              f"{'identical' if same else 'DIFFER'}", flush=True)
        rows.append((n, ms[True], ms[False]))
    return rows


def bench_hybrid(sizes: list[int], steps: int, repeats: int) -> None:
    """HybridSLAM / UHS rows (N = 100): time per step including the amortised fusions,
    and a full ``loop`` run with UHS against real time, next to their targets."""
    for cls in (HybridSLAM, UnscentedHybridSLAM):
        for m in sizes:
            t = time_filter_step(cls, m, steps=steps, repeats=repeats, window=20,
                                 n_particles=100)
            note = _target_text(1e3 * t, UHS_STEP_TARGET_MS, "ms") \
                if cls is UnscentedHybridSLAM and m == 200 else ""
            print(f"filters  {cls.__name__:<19} N=100 M={m:<5d} {1e3 * t:8.3f} ms/step "
                  f"(5 obs from a sliding window of 20; fusion every 80 steps, amortised)"
                  f"{note}", flush=True)
    env = make_slam_env("loop", filter="uhs", n_particles=100)
    t0 = time.perf_counter()
    rec = run_episode(env, seed=0)
    wall = time.perf_counter() - t0
    env.close()
    sim = rec.summary["sim_seconds"]
    print(f"filters  UnscentedHybridSLAM full loop: {rec.summary['steps']} steps, {sim:.0f} s "
          f"simulated in {wall:.2f} s wall = {sim / wall:.1f}x real time "
          f"(position RMSE {rec.summary['position_rmse']:.3f} m)"
          f"{_target_text(wall, UHS_LAP_TARGET_S, 's')}", flush=True)


def _single_thread(argv: list[str]) -> None:
    """Re-execute with single-threaded BLAS unless already configured."""
    if os.environ.get("UHS_BENCH_CHILD") or all(v in os.environ for v in THREAD_VARS):
        return
    env = dict(os.environ, UHS_BENCH_CHILD="1")
    for v in THREAD_VARS:
        env.setdefault(v, "1")
    os.execve(sys.executable, [sys.executable, "-m", "uhs_lab.bench", *argv], env)


def main(argv: list[str] | None = None, prog: str = "python -m uhs_lab bench") -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    helper = commandline.HelpFormatter
    parser = commandline.ArgumentParser(prog=prog, description=__doc__,
                                     formatter_class=commandline.HelpFormatter)
    parser.add_argument("--threads", action="store_true",
                        help="keep the BLAS thread settings of the environment")
    sub = parser.add_subparsers(dest="what", required=True)
    p = sub.add_parser("env", help="raw environment steps per second", formatter_class=helper)
    p.add_argument("--scenarios", nargs="+", default=["loop", "corridor"], help="presets")
    p.add_argument("--steps", type=int, default=20000, help="steps per repeat")
    p.add_argument("--repeats", type=int, default=3, help="repeats (the best is reported)")
    p = sub.add_parser("filters", help="filter time per step vs map size",
                       formatter_class=helper)
    p.add_argument("--sizes", nargs="+", type=int, default=[100, 200, 400, 800],
                   help="mapped landmarks M")
    p.add_argument("--particles", nargs="+", type=int, default=[100, 1000],
                   help="particle counts N")
    p.add_argument("--steps", type=int, default=200, help="steps per repeat")
    p.add_argument("--repeats", type=int, default=3, help="repeats (the best is reported)")
    p = sub.add_parser("particles", help="the particle filters, both backends side by side",
                       formatter_class=helper)
    p.add_argument("--particles", nargs="+", type=int, default=[100, 1000],
                   help="particle counts N")
    p.add_argument("--steps", type=int, default=200, help="steps per repeat")
    p.add_argument("--repeats", type=int, default=3, help="repeats (the best is reported)")
    p = sub.add_parser("soak", help="bounded maps and healthy covariances under clutter",
                       formatter_class=helper)
    p.add_argument("--filters", nargs="+", default=list(SOAK_FILTERS), help="filters")
    p.add_argument("--steps", type=int, default=100_000, help="control steps per filter")
    p = sub.add_parser("rl", help="full-stack steps/s for RL (env + belief + reward)",
                       formatter_class=helper)
    p.add_argument("--steps", type=int, default=10000, help="steps per repeat")
    p.add_argument("--repeats", type=int, default=2, help="repeats (the best is reported)")
    p = sub.add_parser("vector", help="the natively batched envs (gym.make_vec's default)",
                       formatter_class=helper)
    p.add_argument("--steps", type=int, default=400, help="batched steps per repeat")
    p.add_argument("--repeats", type=int, default=2, help="repeats (the best is reported)")
    p = sub.add_parser("association",
                       help="FastSLAM's ML association on the corridor, pruned vs unpruned",
                       formatter_class=helper)
    p.add_argument("--particles", nargs="+", type=int, default=[100, 1000],
                   help="particle counts N")
    p.add_argument("--steps", type=int, default=2000, help="corridor steps")
    p.add_argument("--late-map", type=int, default=0, metavar="M",
                   help="instead: the timed scans late on a road of M mapped landmarks")
    args = parser.parse_args(argv)
    if not args.threads:
        _single_thread(argv)
    print(f"# uhs_lab.bench {args.what}: python {sys.version.split()[0]}, numpy "
          f"{np.__version__}, BLAS threads {os.environ.get('OPENBLAS_NUM_THREADS', 'default')}",
          flush=True)
    if args.what == "env":
        bench_env(args.scenarios, args.steps, args.repeats)
    elif args.what == "rl":
        bench_rl(args.steps, args.repeats)
    elif args.what == "vector":
        bench_vector(args.steps, args.repeats)
    elif args.what == "soak":
        bench_soak(args.filters, args.steps)
    elif args.what == "association" and args.late_map:
        bench_late_map(args.particles, args.late_map)
    elif args.what == "association":
        bench_association(args.particles, args.steps)
    elif args.what == "particles":
        bench_particles(args.particles, 200, args.steps, args.repeats)
    elif args.what == "filters":
        bench_filters(args.sizes, args.steps, args.repeats)
        bench_new_landmarks(2000, args.repeats)
        bench_particles(args.particles, 200, max(args.steps // 2, 20), args.repeats)
        bench_hybrid([200, 800], max(args.steps, 160), args.repeats)
    return 0


if __name__ == "__main__":
    sys.exit(main(prog="python -m uhs_lab.bench"))
