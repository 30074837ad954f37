"""FastSLAM's belief and Gaussian export: the particle set's moments
(:class:`ParticleBelief`, a part of :class:`filters.fastslam.FastSLAM`).

The pose moments, the map of the belief (the best particle's, or the weighted mean per
label) and the moment-matched Gaussian over pose and landmarks that the hybrid filters
fuse (thesis eq. 3.16-3.19), with the small-sample factor of the particle spread; the
arithmetic is :mod:`filters.moments`'.
"""

from __future__ import annotations

import numpy as np

from filters import moments
from filters.base import Belief
from filters.landmark_store import LandmarkBlock
from filters.resampling import normalise_log_weights

#: what ``spread_correction`` may be (``True`` reads ``"pose"``)
SPREAD_CORRECTIONS = (False, "pose", "full")


def check_spread_correction(value: bool | str) -> bool | str:
    """``spread_correction`` checked: ``False``, ``"pose"`` or ``"full"`` (``True`` is
    ``"pose"``)."""
    if isinstance(value, (bool, np.bool_)):
        value = "pose" if value else False
    if value not in SPREAD_CORRECTIONS:
        raise ValueError(f"spread_correction must be True, False, 'pose' or 'full', "
                         f"got {value!r}")
    return value


class ParticleBelief:
    """Belief and export of :class:`filters.fastslam.FastSLAM` (a part of it: it reads
    the filter's particles, weights, store and existence settings)."""

    def _reported(self, lm: LandmarkBlock) -> np.ndarray:
        """Landmarks that are part of the estimate: active and, with existence on,
        confirmed (tentative ones may be clutter)."""
        if not self.existence:
            return lm.active
        return self.existence_model.reported(lm)

    def spread_factor(self, w: np.ndarray | None = None) -> float:
        """Small-sample factor ``n_e / (n_e - 4)`` of the particle spread under weights
        ``w`` (default: the current ones), ``n_e`` counted over the particles' Eve
        indices (:func:`filters.moments.spread_factor`).

        With ``spread_correction="pose"`` only the *pose* block of the spread is scaled
        (:func:`filters.moments.moment_match` says why), with ``"full"`` all of it.
        """
        return moments.spread_factor(self.eve, self.weights if w is None else w)

    def pose_moments(self, w: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Weighted pose mean ``(3,)`` and covariance ``(3, 3)`` under weights ``w``
        (default: the current ones): the particle spread (scaled by :meth:`spread_factor`
        with ``spread_correction``) plus the mean per-particle pose covariance."""
        self._require_reset()
        w = self.weights if w is None else w
        factor = self.spread_factor(w) if self.spread_correction else 1.0
        return moments.pose_moments(self.poses, w, self._pose_spread_cov(), factor)

    def landmark_estimate(self, w: np.ndarray | None = None
                          ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The map of the belief under weights ``w`` (default: the current ones): the
        best particle's or the weighted mean per label (``belief_map``), as ``(ids (K,),
        means (K, 2), covs (K, 2, 2))`` — without the pose moments of :meth:`belief`."""
        self._require_reset()
        w = self.weights if w is None else w
        if self.belief_map == "best" or self.n_slots == 0:
            best = int(np.argmax(w))
            lm = self.store.get_particle(best, self.n_slots)
            act = self._reported(lm)
            ids, means, covs = lm.labels[act], lm.means[act], lm.covs[act]
        else:
            ids, means, covs, _ = self._label_moments(w)
        return ids.astype(np.int64), means.copy(), covs.copy()

    def _belief(self) -> Belief:
        logw, w = normalise_log_weights(self.logw)
        mean, cov = self.pose_moments(w)
        ids, means, covs = self.landmark_estimate(w)
        return Belief(
            pose_mean=mean, pose_cov=cov, landmark_ids=ids,
            landmark_means=means, landmark_covs=covs, joint_cov=None,
            particle_poses=self.poses.copy(), particle_weights=w, ess=self.last_ess,
            counters={**self.counters, "resamples": self.resample_count},
        )

    def _label_moments(self, w: np.ndarray):
        lm = self.store.get_all(self.n_slots)
        return moments.label_moments(lm.means, lm.covs, lm.labels, self._reported(lm),
                                     w)

    def posterior_gaussian(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Moment-matched Gaussian over ``(pose, landmarks)`` (thesis eq. 3.16–3.19,
        :func:`filters.moments.moment_match`). Landmarks correspond across particles by
        label and are included when present in particles holding at least half the
        weight. Returns ``(mean (3 + 2K,), cov (3 + 2K, 3 + 2K), labels (K,))``.
        """
        self._require_reset()
        _, w = normalise_log_weights(self.logw)
        pose_mean, _ = self.pose_moments(w)
        labels, _, _, per = self._label_moments(w)
        factor = self.spread_factor(w) if self.spread_correction else 1.0
        pose_covs = self._pose_spread_cov()
        mean, cov = moments.moment_match(self.poses, pose_covs, w, pose_mean, per, factor,
                                         block=self.spread_correction or "pose")
        return mean, cov, labels
