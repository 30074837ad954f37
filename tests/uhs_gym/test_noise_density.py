"""Noise-model densities: normalised, and matching Monte Carlo draws of the samplers."""

import numpy as np
import pytest

from uhs_gym.models.noise import Gaussian, Mixture, StudentT

MODELS = [Gaussian([0.5, 0.1]), Mixture([0.5, 0.1], weight=0.3),
          Mixture([0.5, 0.1], weight=0.3, exp_scale=[2.0, 0.05], symmetric=True),
          Mixture([0.5, 0.1], weight=1.0), StudentT([0.5, 0.1], dof=3.0)]


@pytest.mark.parametrize("model", MODELS, ids=lambda m: type(m).__name__)
def test_density_integrates_to_one(model):
    x0 = np.linspace(-15.0, 25.0, 1601)
    x1 = np.linspace(-3.0, 5.0, 1601)
    grid = np.stack(np.meshgrid(x0, x1, indexing="ij"), -1)
    mass = np.trapezoid(np.trapezoid(np.exp(model.logpdf(grid)), x1, axis=1), x0)
    assert mass == pytest.approx(1.0, abs=3e-3)  # the Student-t's tails beyond the grid


@pytest.mark.parametrize("model", MODELS, ids=lambda m: type(m).__name__)
def test_box_probabilities_match_the_sampler(model):
    rng = np.random.default_rng(0)
    draws = model.sample(rng, 200_000)
    for lo, hi in (((-0.5, -0.1), (0.5, 0.1)), ((0.2, 0.0), (1.5, 0.3)), ((-2, -1), (0, 0))):
        inside = np.mean(np.all((draws >= lo) & (draws <= hi), axis=1))
        a = np.linspace(lo[0], hi[0], 401)
        b = np.linspace(lo[1], hi[1], 401)
        grid = np.stack(np.meshgrid(a, b, indexing="ij"), -1)
        p = np.trapezoid(np.trapezoid(np.exp(model.logpdf(grid)), b, axis=1), a)
        se = np.sqrt(max(p * (1 - p), 1e-6) / len(draws))
        assert inside == pytest.approx(p, abs=5 * se + 1e-4)


def test_density_needs_positive_sigmas_and_the_right_shape():
    with pytest.raises(ValueError, match="sigma > 0"):
        Gaussian([0.0, 0.1]).logpdf(np.zeros(2))
    with pytest.raises(ValueError, match="shape"):
        Gaussian([0.1, 0.1]).logpdf(np.zeros(3))
    assert Gaussian([0.1, 0.1]).logpdf(np.zeros((4, 5, 2))).shape == (4, 5)
