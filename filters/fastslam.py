"""FastSLAM 1.0 and 2.0: Rao-Blackwellised particle filters, vectorised over particles.

Thesis §2.3.2, §3.1, §3.5–3.7, Appendices B–C; DESIGN §7 and §10. Every particle holds a
pose and its own map of independent 2-D landmark EKFs in a
:mod:`~filters.landmark_store` (dense arrays, or a shared persistent tree). Predict,
weighting, landmark updates, association and resampling run over the particle axis —
compiled kernels (:mod:`filters.kernels`, ``backend="numba"``, the default) or numpy
(``backend="numpy"``, the reference: the same results, tested); the only Python loops
are over the few observations of a scan. The update's parts live in their own modules:
:mod:`filters.known_update` (known ids) and :mod:`filters.ml_association`.

Association (``association=``):

* ``"known"`` — ids from the env; an id maps to the same slot in every particle.
* ``"ml"`` — per particle, maximum likelihood over its landmarks within the sensor's
  reach; an observation whose best likelihood is below ``p0`` starts a new landmark
  (thesis §3.6.1–3.6.2). ``ml_sample=True`` draws the association at random in
  proportion to the likelihoods instead (new landmark weighted by ``p0``).

Landmark existence (thesis §3.6.3): log-odds ``+logodds_hit`` when associated,
``-logodds_miss`` when inside the sensor footprint and not seen; below ``logodds_min``
the landmark is removed from that particle, so clutter does not stay in the map.
Landmarks correspond across particles by a *label*: the id under known association;
under ``"ml"`` the label given when the landmark was created (all particles that create
a landmark from the same observation share it), which resampling preserves.
"""

from __future__ import annotations

import math
from abc import abstractmethod

import numpy as np

from filters import kernels
from filters.base import SLAMFilter
from filters.existence import Existence, inv2
from filters.footprint import SensorFootprint
from filters.known_update import InnovationRows, KernelTerms, KnownAssociation
from filters.landmark_ekf import RangeBearingEKF
from filters.landmark_store import (
    DenseStore,
    LandmarkBlock,
    LandmarkStore,
    TreeStore,
)
from filters.logodds import LogOdds
from filters.ml_association import MLAssociation
from filters.moments import sym
from filters.particle_belief import ParticleBelief, check_spread_correction
from filters.pose_draw import draw_poses
from filters.resampling import (
    RESAMPLERS,
    effective_sample_size,
    normalise_log_weights,
    resample_indices,
)
from filters.slot_bounds import SlotBounds
from uhs_gym.geometry import wrap_angle
from uhs_gym.models.noise import Gaussian
from uhs_gym.models.sensor import (
    inverse_observe,
    inverse_observe_jacobians,
    observe,
)
from uhs_gym.models.vehicle import motion, motion_jacobians
from uhs_gym.validation import check_int, check_positive, check_range

LOG_2PI = math.log(2.0 * math.pi)
#: most particles a filter takes
MAX_PARTICLES = 1_000_000


# ---------------------------------------------------------------------- batched 2x2 algebra

def gauss_loglik(nu: np.ndarray, s: np.ndarray) -> np.ndarray:
    """``log N(nu; 0, S)`` for ``nu (..., 2)``, ``S (..., 2, 2)``."""
    s_inv, det = inv2(s)
    d2 = np.einsum("...i,...ij,...j->...", nu, s_inv, nu)
    return -0.5 * (d2 + np.log(det)) - LOG_2PI


class FastSLAM(KnownAssociation, MLAssociation, ParticleBelief, SLAMFilter):
    """Base of :class:`FastSLAM1` and :class:`FastSLAM2` (same options).

    Options (ranges are checked; a value outside raises a ``ValueError``):
        n_particles: N in [1, 1e6].
        association: ``"known"`` or ``"ml"``.
        resampling: ``"systematic"`` (default), ``"stratified"`` or ``"multinomial"``.
        resample_threshold: resample when ESS < this fraction of N (default 0.75).
        store: ``"dense"`` or ``"tree"`` (shared persistent landmark tree, §3.7).
        new_landmark_nis: the new-landmark threshold, a squared Mahalanobis distance
            (default 9.21, chi-square 99 %, 2 dof; in (0, 1e6]); how it is used is
            ``new_landmark``'s.
        new_landmark: ``"likelihood"`` (default; Montemerlo's rule): a new landmark when
            every candidate's likelihood is below ``p0``, the likelihood of an
            innovation at ``new_landmark_nis`` under ``S = 2 R``; ``"gate"``: a new
            landmark when no candidate lies within ``new_landmark_nis`` of the
            observation under the candidate's own innovation covariance ``S`` (the
            Gaussian filters' nearest-neighbour gate), the most likely gated candidate
            otherwise. The two differ when ``S`` is far from ``2 R``: FastSLAM 2.0's
            ``S`` holds the proposal's pose covariance, and a landmark seen few times
            has a wide ``Sigma``, so under ``"likelihood"`` a revisited landmark at a
            small normalised distance can lose to ``p0`` and be mapped again.
        ml_sample: draw associations in proportion to likelihood.
        existence: use log-odds existence with negative evidence (default: on for
            ``"ml"``, off for ``"known"``).
        logodds_hit, logodds_miss, logodds_min: existence evidence and removal threshold.
        logodds_max: log-odds are clamped here, so a landmark that stops being seen (a
            duplicate, a moved object) is removed within a bounded number of scans.
        logodds_confirm: with existence on, only landmarks at or above this log-odds
            (seen again after creation) appear in the belief and the exported Gaussian;
            a new landmark starts at 0.
        merge_nis: with existence on, two landmarks of one particle closer than this
            squared Mahalanobis distance after a scan are duplicates and the younger one
            is removed. The covariance is the sum of theirs plus the laser noise in
            Cartesian at the landmark (``G_z R G_z^T``): points the sensor cannot tell
            apart are one landmark.
        max_range, fov_deg: the sensor footprint for association candidates and
            negative evidence [m], [deg] (default: unlimited range, 360 deg).
        max_detections: the laser's detections per scan (``K_max``, in [1, 10000]): a
            scan that holds this many reported only the nearest, so with existence on
            the negative evidence stops at the farthest of them
            (:func:`~filters.association.footprint_range`; default: no limit).
        occlusion_radius: with existence on, a landmark behind one of the scan's
            detections within this radius [m] of its line of sight (the occluder's and
            its own extent) is shadowed and gets no negative evidence (default 0: off;
            [0, 100]).
        belief_map: landmarks in :meth:`belief`: ``"best"`` particle's map or the
            weighted ``"mean"`` per label.
        spread_correction: scale the particle spread in the reported pose covariance
            and in :meth:`posterior_gaussian` by :meth:`spread_factor` (a small-sample
            correction): ``True`` or ``"pose"`` (the pose block), ``"full"`` (in
            :meth:`posterior_gaussian` the whole spread, landmarks and cross terms too)
            or ``False``. Off by default
            (over a long run all particles descend from one ancestor and the factor
            saturates); the hybrid filters turn it on for their short submaps, where it
            makes the fused map consistent with 100 particles.
        backend: ``"numba"`` (default): the hot loops as compiled kernels
            (:mod:`filters.kernels`); ``"numpy"``: the reference implementation. The same
            results (the tests compare them on seeded episodes).

    The belief's ``ess`` is the effective sample size of the last scan's weights,
    before any resampling (after resampling the weights are uniform).
    """

    supported_associations = ("known", "ml")

    def __init__(self, vehicle=None, motion_noise_cov=None, sensor_noise_cov=None, *,
                 motion_noise=None, sensor_noise=None,
                 n_particles: int = 100, association: str = "known",
                 resampling: str = "systematic", resample_threshold: float = 0.75,
                 store: str = "dense", new_landmark_nis: float = 9.21,
                 new_landmark: str = "likelihood", ml_sample: bool = False,
                 existence: bool | None = None, logodds_hit: float = 1.0,
                 logodds_miss: float = 0.6, logodds_min: float = -1.5,
                 logodds_max: float = 4.0, logodds_confirm: float = 0.5,
                 merge_nis: float = 4.0,
                 max_range: float | None = None, fov_deg: float = 360.0,
                 max_detections: int | None = None, occlusion_radius: float = 0.0,
                 belief_map: str = "best", spread_correction: bool | str = False,
                 backend: str = "numba") -> None:
        super().__init__(vehicle, motion_noise_cov, sensor_noise_cov, association,
                         motion_noise=motion_noise, sensor_noise=sensor_noise)
        check_int("n_particles", n_particles, minimum=1, maximum=MAX_PARTICLES)
        self.backend = kernels.check_backend(backend)
        if resampling not in RESAMPLERS:
            raise ValueError(f"resampling must be one of {list(RESAMPLERS)}, "
                             f"got {resampling!r}")
        check_range("resample_threshold", resample_threshold, 0.0, 1.0)
        if store not in ("dense", "tree"):
            raise ValueError(f"store must be one of ['dense', 'tree'], got {store!r}")
        check_positive("new_landmark_nis", new_landmark_nis, maximum=1e6)
        if new_landmark not in ("likelihood", "gate"):
            raise ValueError(f"new_landmark must be one of ['likelihood', 'gate'], "
                             f"got {new_landmark!r}")
        self.new_landmark = new_landmark
        self.new_landmark_nis = float(new_landmark_nis)
        self._innov = self._innov_terms = None  # last_innovation, made on first access
        self.existence_model = Existence(
            LogOdds(logodds_hit, logodds_miss, logodds_min, logodds_max), logodds_confirm,
            merge_nis)
        self.footprint = SensorFootprint(max_range, fov_deg, max_detections)
        self.occlusion_radius = check_range("occlusion_radius", occlusion_radius, 0.0, 100.0)
        if belief_map not in ("best", "mean"):
            raise ValueError(f"belief_map must be one of ['best', 'mean'], got {belief_map!r}")
        self.n_particles = int(n_particles)
        self.resampling = resampling
        self.resample_threshold = float(resample_threshold)
        self.store_kind = store
        self.ml_sample = bool(ml_sample)
        self.existence = (association == "ml") if existence is None else bool(existence)
        self.belief_map = belief_map
        #: ``False``, ``"pose"`` or ``"full"`` (``True`` reads ``"pose"``)
        self.spread_correction = check_spread_correction(spread_correction)
        s0 = 2.0 * self.sensor_noise_cov
        self.log_p0 = float(-0.5 * (new_landmark_nis + math.log(np.linalg.det(s0))) - LOG_2PI)
        self._log_det_r = math.log(np.linalg.det(self.sensor_noise_cov))
        self._prune_limit = kernels.prune_limit(self.log_p0, self.new_landmark_nis,
                                                new_landmark == "gate", self._log_det_r)
        self._scan_columns = None
        self._sample_motion_model = self.motion_noise is not None and \
            not isinstance(self.motion_noise, Gaussian)
        self._weigh_sensor_model = self.sensor_noise is not None and \
            not isinstance(self.sensor_noise, Gaussian)
        self._chol_q = np.linalg.cholesky(self.motion_noise_cov + 1e-300 * np.eye(2)) \
            if np.all(np.linalg.eigvalsh(self.motion_noise_cov) > 0) else \
            np.sqrt(np.maximum(self.motion_noise_cov, 0.0))

    # ------------------------------------------------------------------ state

    def _make_store(self) -> LandmarkStore:
        n = self.n_particles
        return DenseStore(n) if self.store_kind == "dense" else \
            TreeStore(n, compiled=self.backend == "numba")

    def _reset(self, pose0: np.ndarray, cov0: np.ndarray) -> None:
        n = self.n_particles
        self.poses = np.tile(pose0, (n, 1))
        if np.any(cov0):
            a = np.linalg.cholesky(cov0 + 1e-12 * np.eye(3))
            self.poses += self.rng.standard_normal((n, 3)) @ a.T
            self.poses[:, 2] = wrap_angle(self.poses[:, 2])
        self.logw = np.full(n, -math.log(n))
        self.store = self._make_store()
        self._bounds = SlotBounds()  # refreshed for the slots each scan writes
        self.n_slots = 0
        self._slot_of_id: dict[int, int] = {}
        self._next_label = 0
        self.resample_count = 0
        self.last_ess = float(n)
        # Eve index: the particle each one descends from at reset (Lee & Whiteley 2018)
        self.eve = np.arange(n)

    @property
    def weights(self) -> np.ndarray:
        return normalise_log_weights(self.logw)[1]

    # ------------------------------------------------------------------ predict

    def _sample_controls(self, u: np.ndarray) -> np.ndarray:
        if self._sample_motion_model:
            # the odometry is u_true + n_u and ``u`` is already u - E[n_u]: the true
            # control of a particle is u - (n - E[n_u]) with n drawn from the model
            n = self.motion_noise.sample(self.rng, self.n_particles)
            return u - (n - self.motion_noise_mean)
        return u + self.rng.standard_normal((self.n_particles, 2)) @ self._chol_q.T

    def _true_density_loglik(self, z: np.ndarray, lm: LandmarkBlock) -> np.ndarray:
        """``log p(z | x_n)`` under the sensor noise model, ``(K, N)``: an unbiased
        one-sample estimate of ``int p_noise(z - h(x_n, m)) N(m; mu, Sigma) dm`` (one
        landmark draw per particle and observation), so the weights are those of a
        random-weight particle filter with the exact likelihood."""
        mu, sig = lm.means, lm.covs
        a = np.maximum(sig[..., 0, 0], 0.0)
        l00 = np.sqrt(a)
        l10 = np.divide(sig[..., 0, 1], l00, out=np.zeros_like(l00), where=l00 > 0)
        l11 = np.sqrt(np.maximum(sig[..., 1, 1] - l10 * l10, 0.0))
        eps = self.rng.standard_normal(mu.shape)
        m = np.stack([mu[..., 0] + l00 * eps[..., 0],
                      mu[..., 1] + l10 * eps[..., 0] + l11 * eps[..., 1]], axis=-1)
        nu = z[:, None, :] - observe(self.poses[None], m)
        nu[..., 1] = wrap_angle(nu[..., 1])
        # ``z`` had E[n_z] removed: the noise itself is nu + E[n_z]
        return self.sensor_noise.logpdf(nu + self.sensor_noise_mean)

    # ------------------------------------------------------------------ update

    def _update(self, z: np.ndarray, ids: np.ndarray | None) -> None:
        self.last_innovation = None
        n = self.n_particles
        # at most len(z) new slots this scan: size ``used`` once
        # slot-major (a transposed view): a slot's particles are contiguous, for the
        # compiled association
        used = np.zeros((self.n_slots + len(z), n), dtype=bool).T
        if self.association == "known":
            slots_per_obs, n_new_obs = self._update_known(z, ids, used)
        else:
            slots_per_obs, n_new_obs = self._update_ml(z, used)
        n_obs = slots_per_obs.shape[1]
        if self.existence or self.association != "known":  # the bounds' only readers
            self._bounds.refresh(self.store, np.unique(slots_per_obs),
                                 compiled=self.backend == "numba")
        if self.existence and self.n_slots:
            ex = self.existence_model
            bounds = self._bounds if self.prune_association else None
            reach = self.footprint.evidence_range(z)
            ex.negative_evidence(self.store, self.n_slots, self.poses, used, reach,
                                 self.half_fov, z, self.occlusion_radius, bounds=bounds)
            if ex.merge_nis > 0 and n_obs:
                ex.merge_duplicates(self.store, self.n_slots, self.poses, slots_per_obs,
                                    self.sensor_noise_cov, bounds=bounds,
                                    compiled=self.backend == "numba")
        self.logw, w = normalise_log_weights(self.logw)
        self.last_ess = effective_sample_size(w)
        if self.last_ess < self.resample_threshold * n:
            idx = resample_indices(w, self.rng, self.resampling)
            self._resample(idx)
            self.resample_count += 1
        self.counters["new_landmarks"] += n_new_obs
        self.counters["associated"] += n_obs - n_new_obs

    def _pose_position_trace(self) -> np.ndarray:
        """``(N,)``: trace of the position block of the pose covariance the association
        likelihood includes (FastSLAM 1.0: none)."""
        return np.zeros(self.n_particles)

    def _update_landmarks(self, z: np.ndarray, slots: np.ndarray, is_new: np.ndarray,
                          labels: np.ndarray) -> None:
        """A scan's landmark EKF updates (associated) and initialisations (new) from the
        poses, all at once: observation ``z[k]`` went to slot ``slots[k, i]`` of particle
        ``i`` (``(K, N)``; distinct per particle, so the updates are independent)."""
        if self.backend == "numba" and isinstance(self.store, DenseStore):
            ex = self.existence_model
            kernels.update_landmarks(self.store.data, z, slots, is_new, labels, self.poses,
                                     self.sensor_noise_cov, ex.logodds.hit, ex.logodds.maximum)
            return
        rows = np.broadcast_to(np.arange(self.n_particles), slots.shape)
        zb = np.broadcast_to(z[:, None, :], slots.shape + (2,))
        old = ~is_new
        if old.any():
            r, s = rows[old], slots[old]
            lm = self.store.get_pairs(r, s)
            mu, sig = RangeBearingEKF(self.poses[r], lm.means, lm.covs, zb[old],
                                      self.sensor_noise_cov).posterior()
            self.store.set(r, s, means=mu, covs=sig,
                           logodds=self.existence_model.hit_logodds(lm.logodds))
        if is_new.any():
            r = rows[is_new]
            mu, sig = self._new_landmarks(self.poses[r], zb[is_new], (r.size,))
            self.store.set(r, slots[is_new], means=mu, covs=sig, logodds=np.zeros(r.size),
                           active=np.ones(r.size, dtype=bool), labels=labels[is_new])

    def _new_landmarks(self, poses: np.ndarray, z: np.ndarray, shape: tuple[int, ...]
                       ) -> tuple[np.ndarray, np.ndarray]:
        """Landmarks started from observations ``z`` seen from ``poses`` (broadcast to
        ``shape``): means ``h^-1(x, z)`` and covariances ``G_z R G_z^T``."""
        zr = np.broadcast_to(z, shape + (2,))
        _, gz = inverse_observe_jacobians(poses, zr)
        return (inverse_observe(poses, zr),
                sym(gz @ self.sensor_noise_cov @ np.swapaxes(gz, -1, -2)))

    def resample(self, idx: np.ndarray | None = None) -> None:
        """Resample now: particle ``k`` becomes a copy of particle ``idx[k]`` (default:
        indices drawn from the weights by the filter's ``resampling`` scheme); weights
        become uniform and the Eve indices follow their ancestors."""
        self._require_reset()
        n = self.n_particles
        if idx is None:
            idx = resample_indices(self.weights, self.rng, self.resampling)
        idx = np.asarray(idx)
        if idx.shape != (n,) or not np.issubdtype(idx.dtype, np.integer) or \
                idx.min() < 0 or idx.max() >= n:
            raise ValueError(f"idx must be {n} integers in [0, {n}), got {idx!r}")
        self._resample(idx)
        self.resample_count += 1

    def _resample(self, idx: np.ndarray) -> None:
        self.poses = self.poses[idx]
        self.eve = self.eve[idx]
        self.store.resample(idx)
        self.logw = np.full(self.n_particles, -math.log(self.n_particles))

    # ------------------------------------------------------------------ hooks (FS1 / FS2)

    def _association_pose(self) -> np.ndarray:
        return self.poses

    def _association_pose_cov(self) -> np.ndarray | None:
        """The pose covariances ``(N, 3, 3)`` the association likelihood includes
        (FastSLAM 1.0: none)."""
        return None

    @abstractmethod
    def _association_ekf(self, zi, lm) -> RangeBearingEKF:
        """The EKF terms ``(N, C)`` of one observation under every slot of every
        particle (its association likelihoods and distances)."""

    @abstractmethod
    def _weigh_known(self, z, lm, is_new) -> None:
        """Weight (and, for FS2, condition) the particles on a scan's known observations
        ``z (K, 2)`` of landmarks ``lm`` (arrays ``(K, N, ...)``; ``is_new (K, N)``)."""

    def _propose(self, zi, lm, slots, rows_mask) -> None:
        """FastSLAM 2.0's proposal step for the associated rows (FS1: nothing)."""

    def _finish_proposal(self) -> None:
        """FastSLAM 2.0 samples its poses here (FS1: nothing)."""

    def _pose_spread_cov(self) -> np.ndarray:
        return np.zeros((self.n_particles, 3, 3))


class FastSLAM1(FastSLAM):
    """FastSLAM 1.0: poses sampled from the motion model, weights from the landmark
    innovation likelihood ``N(z; h(x_n, mu), H_m Sigma H_m^T + R)``.

    Given noise *models* (``motion_noise=``, ``sensor_noise=``) instead of covariances:
    the controls are sampled from the motion model itself; a known-association
    observation weights the particle with the sensor model's density, as the
    one-sample estimate ``p_noise(z - h(x_n, m))`` with ``m ~ N(mu, Sigma)`` — unbiased
    for the exact likelihood ``int p_noise(z - h(x_n, m)) N(m; mu, Sigma) dm``, so the
    filter is a random-weight particle filter with the true likelihood. The landmark EKFs,
    the new-landmark likelihood ``p0`` and the ML association use the models' true mean
    and covariance.

    Example:
        >>> import numpy as np
        >>> from filters import FastSLAM1
        >>> f = FastSLAM1(n_particles=50)
        >>> f.reset(np.zeros(3), seed=1)
        >>> f.predict([2.0, 0.0], 0.1)
        >>> f.update(np.array([[10.0, 0.2]]), ids=[3])
        >>> f.belief().particle_poses.shape
        (50, 3)
    """

    def _predict(self, u: np.ndarray, dt: float) -> None:
        step = kernels.move if self.backend == "numba" else motion
        self.poses = step(self.poses, self._sample_controls(u), dt, self.vehicle)

    def _association_ekf(self, zi, lm):
        return RangeBearingEKF(self.poses[:, None, :], lm.means, lm.covs, zi,
                               self.sensor_noise_cov)

    def _weigh_known(self, z, lm, is_new) -> None:
        with np.errstate(divide="ignore", invalid="ignore"):  # new slots hold zeros
            ekf = RangeBearingEKF(self.poses[None], lm.means, lm.covs,
                                  z[:, None, :], self.sensor_noise_cov)
            ll = self._true_density_loglik(z, lm) if self._weigh_sensor_model else ekf.loglik()
        old = np.flatnonzero(~is_new.any(axis=1))
        rows = [InnovationRows(ekf, old)] if old.size else []
        self._keep_innovation_terms(rows, self.logw.copy())
        self.logw += np.where(is_new, self.log_p0, ll).sum(axis=0)


class FastSLAM2(FastSLAM):
    """FastSLAM 2.0: the pose proposal includes the observations (thesis §3.5).

    Between scans each particle carries a Gaussian ``N(x_hat, P_v)``: prediction moves
    ``x_hat`` with the measured control and propagates ``P_v = F_x P_v F_x^T + F_u Q
    F_u^T``. At a scan, each observation of a mapped landmark weights the particle by
    ``N(z; h(x_hat, mu), H_v P_v H_v^T + H_m Sigma H_m^T + R)`` — the motion term
    included — and then conditions the proposal (Kalman form, no ``P_v^-1`` needed when
    ``P_v`` is singular): ``K = P_v H_v^T S^-1``, ``x_hat += K nu``, ``P_v -= K S K^T``.
    Observations are taken sequentially (the chain rule of the joint likelihood). The
    pose is then sampled from the proposal and landmarks are updated from it.

    Given noise *models*: the proposal and the weights use the models' true mean and
    covariance (the Gaussian moment match of the noise), not their densities — the
    density correction ``p(x) p(z | x) / q(x)`` needs the pose transition density, which
    for a 2-D control noise driving a 3-D pose over several steps has no closed form.
    """

    def _reset(self, pose0, cov0) -> None:
        super()._reset(pose0, cov0)
        self.poses = np.tile(pose0, (self.n_particles, 1))  # x_hat: means, not samples
        self.pose_covs = np.tile(cov0, (self.n_particles, 1, 1))

    def _predict(self, u: np.ndarray, dt: float) -> None:
        if self.backend == "numba":
            self.poses, self.pose_covs = kernels.predict_proposal(
                self.poses, self.pose_covs, u, dt, self.vehicle, self.motion_noise_cov)
            return
        fx, fu = motion_jacobians(self.poses, u, dt, self.vehicle)
        self.pose_covs = sym(fx @ self.pose_covs @ np.swapaxes(fx, -1, -2)
                             + fu @ self.motion_noise_cov @ np.swapaxes(fu, -1, -2))
        self.poses = motion(self.poses, u, dt, self.vehicle)

    def proposal_innovation(self, zi, pose, pcov, mu, sig):
        """FastSLAM 2.0's innovation of ``zi (2,)`` at the proposal ``N(pose, pcov)`` for
        a landmark ``N(mu, sig)`` (batched): ``(nu, S, H_v)`` with ``nu = z - h(pose, mu)``
        (bearing wrapped) and ``S = H_v pcov H_v^T + H_m sig H_m^T + R`` — the density
        that weights the particle."""
        ekf = RangeBearingEKF(pose, mu, sig, zi, self.sensor_noise_cov, pose_cov=pcov)
        return ekf.nu, ekf.s(), ekf.hx()

    def _association_ekf(self, zi, lm):
        return RangeBearingEKF(self.poses[:, None, :], lm.means, lm.covs, zi,
                               self.sensor_noise_cov, pose_cov=self.pose_covs[:, None, :, :])

    def _weigh_known(self, z, lm, is_new) -> None:
        # sequential: each observation conditions the proposal the next one sees
        add = np.zeros(self.n_particles)
        terms = []
        for k in range(len(z)):
            old = ~is_new[k]
            add[~old] += self.log_p0
            if not old.any():
                continue
            every = bool(old.all())
            r = slice(None) if every else np.flatnonzero(old)
            ekf = RangeBearingEKF(self.poses[r], lm.means[k, r], lm.covs[k, r], z[k],
                                  self.sensor_noise_cov, pose_cov=self.pose_covs[r])
            add[r] += ekf.loglik()
            if every:
                terms.append(InnovationRows(ekf, None))
            self.poses[r], self.pose_covs[r] = ekf.condition_pose(self.poses[r])
        self._keep_innovation_terms(terms, self.logw.copy())
        self.logw += add

    def _compiled_known(self) -> bool:
        # its weights are the proposal's Gaussian ones with a sensor model too
        return self.backend == "numba"

    def _update_known_compiled(self, z: np.ndarray, lids: np.ndarray, slot_of: np.ndarray
                               ) -> None:
        """:meth:`_weigh_known`, :meth:`_finish_proposal` and the landmark updates from
        the drawn poses, by the compiled kernels."""
        data, slots, flat = self._known_block(slot_of)
        is_new = ~data.active[slots]  # (K, N)
        prior = self.logw.copy()
        add, innov = kernels.weigh_propose(z, slots, is_new, data, self.poses,
                                           self.pose_covs, self.sensor_noise_cov,
                                           self.log_p0)
        every = np.flatnonzero(~is_new.any(axis=1))
        rows = [InnovationRows(KernelTerms(innov), every)] if every.size else []
        self._keep_innovation_terms(rows, prior)
        self.logw += add
        self._finish_proposal()
        ex = self.existence_model
        kernels.update_landmarks(data, z, np.broadcast_to(slots[:, None], is_new.shape),
                                 is_new, np.broadcast_to(lids[:, None], is_new.shape),
                                 self.poses, self.sensor_noise_cov, ex.logodds.hit,
                                 ex.logodds.maximum)
        self._store_known_block(data, flat)

    def _pose_position_trace(self) -> np.ndarray:
        return self.pose_covs[:, 0, 0] + self.pose_covs[:, 1, 1]

    def _association_pose_cov(self) -> np.ndarray:
        return self.pose_covs

    def _propose(self, zi, lm, slots, rows_mask) -> None:
        r = np.flatnonzero(rows_mask)
        if self.backend == "numba":
            kernels.condition_rows(zi, r, slots, lm.means, lm.covs, self.poses,
                                   self.pose_covs, self.sensor_noise_cov)
            return
        ekf = RangeBearingEKF(self.poses[r], lm.means[r, slots[r]],
                              lm.covs[r, slots[r]], zi, self.sensor_noise_cov,
                              pose_cov=self.pose_covs[r])
        self.poses[r], self.pose_covs[r] = ekf.condition_pose(self.poses[r])

    def _finish_proposal(self) -> None:
        # x ~ N(x_hat, P_v) through a Cholesky factor that takes a singular P_v
        eps = self.rng.standard_normal((self.n_particles, 3))
        if self.backend == "numba":
            kernels.draw_poses(self.poses, self.pose_covs, eps)
            return
        self.poses = draw_poses(self.poses, self.pose_covs, eps)
        self.pose_covs = np.zeros_like(self.pose_covs)

    def _resample(self, idx: np.ndarray) -> None:
        super()._resample(idx)
        self.pose_covs = self.pose_covs[idx]

    def _pose_spread_cov(self) -> np.ndarray:
        return self.pose_covs

