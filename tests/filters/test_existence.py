"""Landmark existence: the duplicate merge against a brute-force pair test."""

import numpy as np
import pytest

from filters.existence import Existence, inv2
from filters.landmark_store import DenseStore
from filters.slot_bounds import SlotBounds
from uhs_gym.models.sensor import inverse_observe_jacobians, observe


def _brute_force_victims(lm, poses, touched, sensor_cov, merge_nis):
    """Every (particle, touched, slot) pair tested with the full 2x2 inverse."""
    n, k = touched.shape
    r = np.arange(n)[:, None]
    mu_t, sig_t = lm.means[r, touched], lm.covs[r, touched]
    _, gz = inverse_observe_jacobians(poses[:, None, :], observe(poses[:, None, :], mu_t))
    s = (sig_t + gz @ sensor_cov @ np.swapaxes(gz, -1, -2))[:, :, None] + lm.covs[:, None]
    d = mu_t[:, :, None, :] - lm.means[:, None, :, :]
    d2 = np.einsum("nkci,nkcij,nkcj->nkc", d, inv2(s)[0], d)
    victims = set()
    for i, j, c in zip(*np.nonzero(d2 < merge_nis), strict=True):
        t = touched[i, j]
        if c == t or not (lm.active[i, c] and lm.active[i, t]):
            continue
        victims.add((i, c if lm.labels[i, c] > lm.labels[i, t] else t))
    return victims


@pytest.mark.parametrize("with_bounds", [False, True])
@pytest.mark.parametrize("mixed", [False, True])
def test_merge_duplicates_removes_exactly_the_brute_force_pairs(with_bounds, mixed):
    """The pruned merge (cheap exact bounds before the pair test: bounding circles, or
    the slots' boxes) removes the same landmarks as testing every pair; the field has
    near-duplicates and a far map. ``mixed``: each particle touched its own slots (as
    after ML association), so a touched landmark's circle over the particles is wide."""
    rng = np.random.default_rng(3)
    n, c, k = 12, 300, 6
    base = rng.uniform(-200, 200, size=(c, 2))
    base[: c // 3] = rng.uniform(-8, 8, size=(c // 3, 2))  # a crowded patch near the car
    base[1::7] = base[::7][: len(base[1::7])] + rng.normal(0, 0.05, (len(base[1::7]), 2))
    store = DenseStore(n, capacity=c)
    a = rng.uniform(0.001, 0.05, size=(n, c))
    covs = np.zeros((n, c, 2, 2))
    covs[..., 0, 0], covs[..., 1, 1] = a, a * rng.uniform(0.5, 2.0, size=(n, c))
    covs[..., 0, 1] = covs[..., 1, 0] = 0.3 * np.sqrt(covs[..., 0, 0] * covs[..., 1, 1])
    means = base[None] + rng.normal(0, 0.03, size=(n, c, 2))
    labels = np.tile(rng.permutation(c), (n, 1))
    active = rng.random((n, c)) < 0.9
    rows = np.repeat(np.arange(n), c)
    slots = np.tile(np.arange(c), n)
    store.set(rows, slots, means=means.reshape(-1, 2), covs=covs.reshape(-1, 2, 2),
              labels=labels.ravel(), active=active.ravel(), logodds=np.zeros(n * c))
    poses = np.column_stack([rng.normal(0, 0.2, (n, 2)), rng.uniform(-np.pi, np.pi, n)])
    if mixed:
        touched = np.stack([rng.choice(c // 3, size=k, replace=False) for _ in range(n)])
    else:
        touched = np.tile(rng.choice(c // 3, size=k, replace=False), (n, 1))
    sensor_cov = np.diag([0.1**2, np.radians(1.0) ** 2])
    ex = Existence(merge_nis=4.0)
    expected = _brute_force_victims(store.get_all(c), poses, touched, sensor_cov, 4.0)
    assert len(expected) > 5  # the field does hold duplicates
    before = store.get_all(c).active.copy()
    bounds = None
    if with_bounds:
        bounds = SlotBounds()
        bounds.refresh(store, np.arange(c))
    ex.merge_duplicates(store, c, poses, touched, sensor_cov, bounds=bounds)
    removed = set(zip(*np.nonzero(before & ~store.get_all(c).active), strict=True))
    assert removed == expected
