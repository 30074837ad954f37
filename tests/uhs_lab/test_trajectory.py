"""TUM export, the map file, and evo's APE/RPE against known answers."""

import numpy as np
import pytest

from uhs_gym.geometry import wrap_angle
from uhs_gym.mapfile import load_map, save_map
from uhs_gym.tum import read_tum, write_tum


def _path(n=200):
    t = np.linspace(0.0, 40.0, n)
    phi = wrap_angle(0.3 * t)
    x, y = 10 * np.sin(0.3 * t), 10 * (1 - np.cos(0.3 * t))  # a circle, heading tangent
    return t, np.column_stack([x, y, phi])


def test_tum_round_trips_through_evos_reader(tmp_path):
    file_interface = pytest.importorskip("evo.tools.file_interface",
                                         reason="evo (extra 'eval') reads TUM files")
    t, poses = _path()
    write_tum(tmp_path / "est.tum", t, poses)
    traj = file_interface.read_tum_trajectory_file(str(tmp_path / "est.tum"))
    np.testing.assert_allclose(traj.timestamps, t, atol=1e-9)
    np.testing.assert_allclose(traj.positions_xyz[:, :2], poses[:, :2], atol=1e-9)
    np.testing.assert_allclose(traj.positions_xyz[:, 2], 0.0)
    yaw = np.array([np.arctan2(2 * (q[0] * q[3] + q[1] * q[2]), 1 - 2 * (q[2]**2 + q[3]**2))
                    for q in traj.orientations_quat_wxyz])
    np.testing.assert_allclose(wrap_angle(yaw - poses[:, 2]), 0.0, atol=1e-8)
    t2, p2 = read_tum(tmp_path / "est.tum")
    np.testing.assert_allclose(p2, poses, atol=1e-8)
    write_tum(tmp_path / "gps.tum", t, poses[:, :2])  # positions only: identity rotation
    np.testing.assert_allclose(read_tum(tmp_path / "gps.tum")[1][:, 2], 0.0)


def test_tum_rejects_bad_input(tmp_path):
    t, poses = _path(5)
    with pytest.raises(ValueError, match="increase strictly"):
        write_tum(tmp_path / "a.tum", t[::-1], poses)
    with pytest.raises(ValueError, match="finite"):
        write_tum(tmp_path / "a.tum", t, np.where(poses == poses[2, 1], np.nan, poses))
    with pytest.raises(ValueError, match=r"\(T, 3\)"):
        write_tum(tmp_path / "a.tum", t, poses[:, :1])
    assert not (tmp_path / "a.tum").exists()
    (tmp_path / "tilt.tum").write_text("0 1 2 0 0.5 0 0 0.866\n")
    with pytest.raises(ValueError, match="not planar"):
        read_tum(tmp_path / "tilt.tum")


def test_map_file_round_trips_and_refuses_bad_maps(tmp_path):
    rng = np.random.default_rng(0)
    a = rng.normal(size=(4, 2, 2))
    covs = a @ np.swapaxes(a, 1, 2)
    ids, means = np.array([4, 1, 9, 2]), rng.normal(size=(4, 2))
    save_map(tmp_path / "m.npz", ids, means, covs, meta={"filter": "uhs"})
    m = load_map(tmp_path / "m.npz")
    np.testing.assert_array_equal(m.ids, ids)
    np.testing.assert_array_equal(m.means, means)
    np.testing.assert_array_equal(m.covs, covs)
    assert m.meta == {"filter": "uhs"} and m.ids.dtype == np.int64
    with np.load(tmp_path / "m.npz", allow_pickle=False) as d:  # plain arrays, no pickle
        assert set(d.files) == {"ids", "means", "covs", "format", "meta"}
    bad = covs.copy()
    bad[0, 0, 1] += 1.0
    with pytest.raises(ValueError, match="symmetric"):
        save_map(tmp_path / "b.npz", ids, means, bad)
    with pytest.raises(ValueError, match="semi-definite"):
        save_map(tmp_path / "b.npz", ids, means, -covs)
    with pytest.raises(ValueError, match="unique"):
        save_map(tmp_path / "b.npz", [1, 1, 2, 3], means, covs)
    assert not (tmp_path / "b.npz").exists()
    np.savez(tmp_path / "other.npz", ids=ids, means=means)
    with pytest.raises(ValueError, match="not a uhs-gym map"):
        load_map(tmp_path / "other.npz")


def _need_evo():
    pytest.importorskip("evo", reason="APE/RPE are computed by evo (extra 'eval')")


def test_ape_of_a_constant_offset_and_of_a_rigid_transform():
    _need_evo()
    from uhs_lab.trajectory import evaluate_trajectory

    t, ref = _path()
    shifted = ref + [0.3, 0.4, 0.0]
    r = evaluate_trajectory(t, shifted, t, ref)
    assert r["ape_rmse"] == pytest.approx(0.5) and r["ape_max"] == pytest.approx(0.5)
    assert r["n_matched"] == len(t)
    # a rigid motion of the whole path: APE without alignment is large, after Umeyama
    # it vanishes, and RPE (relative motion) is zero either way
    c, s = np.cos(0.4), np.sin(0.4)
    moved = np.column_stack([c * ref[:, 0] - s * ref[:, 1] + 5.0,
                             s * ref[:, 0] + c * ref[:, 1] - 2.0, wrap_angle(ref[:, 2] + 0.4)])
    plain = evaluate_trajectory(t, moved, t, ref)
    aligned = evaluate_trajectory(t, moved, t, ref, align="umeyama")
    assert plain["ape_rmse"] > 3.0 and aligned["ape_rmse"] < 1e-6
    assert plain["rpe_trans_rmse"] < 1e-6 and plain["rpe_rot_rmse"] < 1e-6
    # a heading error of 0.1 rad along the path shows in RPE rotation, in degrees
    turned = ref.copy()
    turned[:, 2] = wrap_angle(turned[:, 2] + 0.1 * np.sign(np.sin(t)))
    r = evaluate_trajectory(t, turned, t, ref)
    assert r["ape_rmse"] == pytest.approx(0.0, abs=1e-9) and r["rpe_rot_rmse"] > 1.0
    with pytest.raises(ValueError, match="align"):
        evaluate_trajectory(t, ref, t, ref, align="sim3")


def test_episode_ape_is_its_position_rmse_and_exports_for_evo(tmp_path):
    _need_evo()
    from evo.tools import file_interface

    from uhs_lab import run_episode
    from uhs_lab.slam_env import make_slam_env
    from uhs_lab.trajectory import evaluate_episode, export_episode

    rec = run_episode(make_slam_env("clusters", filter="ekf"), seed=0, max_steps=300)
    r = evaluate_episode(rec)
    assert r["ape_rmse"] == pytest.approx(rec.summary["position_rmse"], rel=1e-9)
    est, ref = export_episode(rec, tmp_path)
    assert file_interface.read_tum_trajectory_file(str(est)).num_poses == 300
    assert file_interface.read_tum_trajectory_file(str(ref)).num_poses == 300


def test_evaluation_refuses_tracks_it_cannot_score():
    _need_evo()
    from uhs_lab.trajectory import evaluate_trajectory

    t, poses = _path(50)
    bad = poses.copy()
    bad[3, 0] = np.nan
    for args, message in (((t, bad, t, poses), "finite"),
                          ((t[:1], poses[:1], t, poses), "at least 2 poses"),
                          ((t[::-1], poses, t, poses), "increase strictly"),
                          ((t + 1e3, poses, t, poses), "share no time stamps")):
        with pytest.raises(ValueError, match=message):
            evaluate_trajectory(*args)
    short = evaluate_trajectory(t[:5], poses[:5], t[:5], poses[:5], rpe_delta=1e3)
    assert np.isnan(short["rpe_trans_rmse"]) and short["ape_rmse"] == pytest.approx(0.0)
