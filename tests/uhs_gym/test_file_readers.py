"""The map and TUM readers against generated data (Hypothesis): what the writer writes
the reader reads back unchanged, and what the writer refuses the reader refuses too."""

from __future__ import annotations

import math
import tempfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from uhs_gym.mapfile import MAX_ID, load_map, save_map
from uhs_gym.tum import read_tum, write_tum

SETTINGS = settings(max_examples=40, deadline=None,
                    suppress_health_check=[HealthCheck.too_slow])
finite = st.floats(-1e6, 1e6, allow_nan=False, allow_infinity=False)


@st.composite
def maps(draw):
    k = draw(st.integers(0, 12))
    ids = draw(st.lists(st.integers(-MAX_ID - 1, MAX_ID), min_size=k, max_size=k,
                        unique=True))
    means = draw(hnp.arrays(float, (k, 2), elements=finite))
    a = draw(hnp.arrays(float, (k, 2, 2), elements=st.floats(-10, 10)))
    covs = a @ np.swapaxes(a, 1, 2)  # symmetric, positive semi-definite
    meta = draw(st.dictionaries(st.text(max_size=8), st.one_of(
        st.integers(-10**6, 10**6), st.text(max_size=8), st.booleans(), st.none(), finite),
        max_size=4))
    return np.array(ids, dtype=np.int64), means, covs, meta


def _tmp() -> Path:
    return Path(tempfile.mkdtemp())


@SETTINGS
@given(maps())
def test_a_written_map_reads_back_unchanged(m):
    ids, means, covs, meta = m
    path = save_map(_tmp() / "m.npz", ids, means, covs, meta=meta)
    back = load_map(path)
    np.testing.assert_array_equal(back.ids, ids)
    np.testing.assert_array_equal(back.means, means)
    np.testing.assert_array_equal(back.covs, covs)
    assert back.meta == meta


BAD_MAPS = {
    "nan mean": lambda ids, means, covs: (ids, np.where(np.arange(means.size).reshape(
        means.shape) == 0, np.nan, means), covs),
    "asymmetric cov": lambda ids, means, covs: (ids, means, covs + np.array([[0, 1], [0, 0]])),
    "duplicate id": lambda ids, means, covs: (np.r_[ids[:-1], ids[:1]], means, covs),
    "uint64 beyond int64": lambda ids, means, covs: (
        np.r_[np.array([2**63], dtype=np.uint64), np.abs(ids[1:]).astype(np.uint64)],
        means, covs),
    "complex mean": lambda ids, means, covs: (ids, means + 1j, covs),
    "float ids": lambda ids, means, covs: (ids + 0.5, means, covs),
}


@SETTINGS
@given(maps().filter(lambda m: len(m[0]) >= 2), st.sampled_from(sorted(BAD_MAPS)))
def test_what_the_writer_refuses_the_reader_refuses(m, bad):
    ids, means, covs, _ = m
    ids, means, covs = BAD_MAPS[bad](ids, means, covs)
    with pytest.raises(ValueError):
        save_map(_tmp() / "m.npz", ids, means, covs)
    path = _tmp() / "raw.npz"  # the same arrays written around save_map
    np.savez(path, ids=ids, means=means, covs=covs, format=np.array("uhs-gym-map/1"),
             meta=np.array("{}"))
    with pytest.raises(ValueError, match=str(path)):
        load_map(path)


@SETTINGS
@given(st.lists(st.tuples(finite, finite, st.floats(-math.pi + 1e-6, math.pi - 1e-6)),
                min_size=1, max_size=30),
       st.floats(0, 1e6), st.lists(st.floats(1e-3, 100.0), min_size=30, max_size=30))
def test_a_written_trajectory_reads_back(poses, t0, steps):
    t = t0 + np.cumsum(steps[: len(poses)])
    p = np.array(poses)
    path = write_tum(_tmp() / "t.tum", t, p)
    back_t, back_p = read_tum(path)
    np.testing.assert_allclose(back_t, t, atol=1e-6 * max(1.0, float(t.max())))
    np.testing.assert_allclose(back_p[:, :2], p[:, :2], atol=1e-6)
    np.testing.assert_allclose(np.angle(np.exp(1j * (back_p[:, 2] - p[:, 2]))), 0.0,
                               atol=1e-8)


BAD_ROWS = {
    "nan": lambda rows: rows[:1] + [rows[1].replace(rows[1].split()[1], "nan", 1)] + rows[2:],
    "backwards": lambda rows: [rows[1], rows[0], *rows[2:]],
    "repeated time": lambda rows: [rows[0], " ".join([rows[0].split()[0], *rows[1].split()[1:]]),
                                   *rows[2:]],
    "zero quaternion": lambda rows: [" ".join(rows[0].split()[:4] + ["0", "0", "0", "0"]),
                                     *rows[1:]],
    "seven fields": lambda rows: [" ".join(rows[0].split()[:7]), *rows[1:]],
    "text": lambda rows: ["t x y z qx qy qz qw", *rows],
}


@SETTINGS
@given(st.integers(3, 10), st.sampled_from(sorted(BAD_ROWS)))
def test_a_damaged_trajectory_is_refused_naming_the_line(n, bad):
    t = np.arange(n) * 0.1
    p = np.column_stack([np.arange(n), np.zeros(n), np.linspace(0, 1, n)])
    path = write_tum(_tmp() / "t.tum", t, p)
    lines = path.read_text().splitlines()
    header = [x for x in lines if x.startswith("#")]
    rows = [x for x in lines if not x.startswith("#")]
    path.write_text("\n".join(header + BAD_ROWS[bad](rows)) + "\n")
    with pytest.raises(ValueError, match=rf"{path}:\d+: "):
        read_tum(path)


def test_an_empty_or_comment_only_trajectory_has_no_poses(tmp_path):
    for text in ("", "# only a comment\n\n"):
        (tmp_path / "t.tum").write_text(text)
        with pytest.raises(ValueError, match="no poses"):
            read_tum(tmp_path / "t.tum")
