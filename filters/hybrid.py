"""HybridSLAM and Unscented HybridSLAM: local FastSLAM submaps fused into a global map.

Thesis Chapter 3 (§3.2, §3.4, §3.5); DESIGN §7 and §10. One implementation, two
configurations: :class:`HybridSLAM` (global :class:`~filters.EKFSLAM`, linear fusion,
local :class:`~filters.FastSLAM1` by default) and :class:`UnscentedHybridSLAM` (global
:class:`~filters.UKFSLAM`, unscented fusion, local :class:`~filters.FastSLAM2`). The
global and local filters are parts, not copies::

    submap k starts ─► local FastSLAM in the frame of x_o (zero uncertainty)
         │                predict / update every step and scan
         │   schedule: k steps, d metres, ESS < min_ess N, or path spread > max_spread
         ▼
    moment-match particles ─► N(L, P_L) over (x_v, l_1..l_K)        (eq. 3.16–3.19;
         │                pose spread scaled by n_e / (n_e - 4): FastSLAM.spread_factor)
         ▼
    fuse into global X = (x_o, m_1..m_M):  identity constraints m_i = x_o ⊕ l_j
         (chi-square gated: known ids fuse failures too, nn/jcbb drop them; linearised
         where each holds), append new x_o ⊕ l_j,
         pose x_o <- x_o ⊕ x_v, marginalise L               (CLSF / map joining)
         ▼
    submap k+1 starts at the new x_o

Between fusions the exposed belief is the global map composed with the current local
estimate: pose ``x_o ⊕ x_v`` with covariance ``J_a P_oo J_a^T + J_b P_v J_b^T``, the
global landmarks, and (known association) the submap's new landmarks composed into the
global frame.
"""

from __future__ import annotations

import math

import numpy as np

from filters.base import Belief, SLAMFilter
from filters.ekf import EKFSLAM
from filters.fastslam import FastSLAM, FastSLAM1, FastSLAM2
from filters.footprint import SensorFootprint
from filters.fusion import (
    GATE_FAILURES,
    LINEARISATIONS,
    LOOP_CLOSURES,
    FusionForm,
    FusionResult,
    LinearFusion,
    UnscentedFusion,
    fuse_submap,
    select_submap,
)
from filters.gaussian import GaussianSLAM
from filters.ukf import UKFSLAM
from uhs_gym.geometry import (
    compose_point,
    compose_point_jacobians,
    compose_pose,
    compose_pose_jacobians,
)
from uhs_gym.validation import check_int, check_positive, check_range

LOCAL_FILTERS = {"fastslam1": FastSLAM1, "fastslam2": FastSLAM2}


class HybridSLAM(SLAMFilter):
    """Global EKF-SLAM map + local FastSLAM submaps (HybridSLAM).

    Options:
        n_particles: particles of the local FastSLAM.
        local: ``"fastslam1"`` (default here) or ``"fastslam2"``.
        submap_steps: end a submap after this many control steps (default 80 = 2 s;
            1 to 1e7).
        submap_distance: ... or after this many metres driven (default: off; (0, 1e6]).
        min_ess: ... or when the local ESS at a scan falls below this fraction of N
            (default 0.1: particle diversity degraded).
        max_spread: ... or when the particles' position spread (1 sigma) exceeds this
            [m] (default: off).
        fusion_gate: chi-square gate of each identity constraint (2 dof, default 13.82,
            99.9 %; in (0, 1e6]).
        gate_failure: what a pair over the gate becomes (:func:`~filters.fusion.fuse_submap`):
            ``"drop"`` (not fused, counted as ``fusion_rejected``), ``"fuse"`` (fused as
            if it had passed) or ``"inflate"`` (fused with its innovation covariance
            inflated to read at the gate); the last two count ``fusion_forced`` and list
            the landmarks in ``last_fusion["forced_ids"]`` (``info["fusion"]``). Never a
            new landmark. Default (``None``): ``"fuse"`` with known ids — an id is
            certain, and EKF/UKF-SLAM apply every known-id observation without a gate, so
            the hybrids get the same information — and ``"drop"`` under ``"nn"`` /
            ``"jcbb"``, where a pair over the gate is a doubtful association. Until
            #43 every failure was dropped (``"drop"``): on the ACFR car park with its raw
            odometry the loop closures were then refused and the hybrids ended 2-4x
            EKF-SLAM's error (``docs/fusion_diagnosis.md``).
        linearisation: where the fusion takes its Jacobians (HybridSLAM) or sigma points
            (UHS) for the identity constraints: ``"consistent"`` (default: at the point
            where each holds, :func:`~filters.fusion.consistent_point`, so a fusion
            carries no information along a rotation of the whole estimate) or
            ``"estimate"`` (at the current estimate, the fusion until #43: on the double
            loop its global map grew overconfident fusion after fusion,
            ``docs/fusion_diagnosis.md``).
        loop_closure: ``"join"`` (default: map joining, :func:`~filters.fusion.fuse_submap`:
            every re-observed landmark a noise-free identity constraint) or ``"select"``
            (the thesis' rule, §5.2, :func:`~filters.fusion.select_submap`: of the two
            estimates of a landmark inside the gate one is kept at random, over the gate
            the global one; counted in ``fusion_selected``).
        max_heading_std: end a submap when the local heading's standard deviation
            passes this [rad] (default: off): submaps as long as the heading allows
            instead of a fixed count of steps.
        loop_closure_time: a landmark fused after not being seen for more than this
            many seconds counts as a loop-closure event (default 30 s).
        association: ``"known"`` (local FastSLAM and fusion by id), ``"nn"`` (local
            ``"ml"`` association; fusion by gated nearest neighbour between the global
            filter's ``gate_accept`` and ``gate_new``: a submap landmark between the
            gates is neither paired nor new, and what the submap knew of it is dropped.
            The global default 4.0 (86 %) is tighter than JCBB's 99 % individual test;
            the real-data studies pass ``global_options={"gate_accept": 9.21}``) or
            ``"jcbb"`` (local ``"ml"``; fusion by joint compatibility of the submap's
            pairing, the constraints' joint NIS under the fusion's linearisation, at the
            global filter's ``jcbb_confidence`` — EKF/UKF-SLAM's JCBB applied to the
            submap as one scan).
        spread_correction: apply the local filter's small-sample factor
            (:meth:`FastSLAM.spread_factor`) to the particle spread it exports: ``True``
            or ``"pose"`` (default: the pose block), ``"full"`` (the whole spread: pose,
            landmarks and their cross terms, so a landmark mapped from the particles'
            poses late in a submap carries the correction too) or ``False``. With 100
            particles the moment-matched submap pose is otherwise overconfident by about
            15 % (FastSLAM 2.0) and the pose NEES leaves its band.
        local_options, global_options: passed to the local / global filter.
        max_range, fov_deg, max_detections: the sensor footprint and the laser's
            detections per scan (for the local filter's negative evidence).

    Submaps end only on scan steps, after the scan's update. The schedule is explicit
    because the thesis leaves it open: shorter submaps approach the global filter,
    longer ones the particle filter.
    """

    supported_associations = ("known", "nn", "jcbb")
    removes_noise_mean = False  # the local filter removes them
    global_cls: type[GaussianSLAM] = EKFSLAM
    default_local = "fastslam1"

    def __init__(self, vehicle=None, motion_noise_cov=None, sensor_noise_cov=None, *,
                 motion_noise=None, sensor_noise=None,
                 n_particles: int = 100, local: str | None = None, submap_steps: int = 80,
                 submap_distance: float | None = None, min_ess: float = 0.1,
                 max_spread: float | None = None, fusion_gate: float = 13.82,
                 gate_failure: str | None = None, max_heading_std: float | None = None,
                 linearisation: str = "consistent", loop_closure: str = "join",
                 loop_closure_time: float = 30.0, association: str = "known",
                 local_options: dict | None = None, global_options: dict | None = None,
                 max_range: float | None = None, fov_deg: float = 360.0,
                 max_detections: int | None = None,
                 spread_correction: bool | str = True) -> None:
        super().__init__(vehicle, motion_noise_cov, sensor_noise_cov, association,
                         motion_noise=motion_noise, sensor_noise=sensor_noise)
        local = local or self.default_local
        if local not in LOCAL_FILTERS:
            raise ValueError(f"local must be one of {sorted(LOCAL_FILTERS)}, got {local!r}")
        check_int("submap_steps", submap_steps, minimum=1, maximum=10**7)
        if submap_distance is not None:
            check_positive("submap_distance", submap_distance, maximum=1e6)
        check_range("min_ess", min_ess, 0.0, 1.0)
        if max_spread is not None:
            check_positive("max_spread", max_spread, maximum=1e6)
        check_positive("fusion_gate", fusion_gate, maximum=1e6)
        if gate_failure is None:
            gate_failure = "fuse" if association == "known" else "drop"
        if gate_failure not in GATE_FAILURES:
            raise ValueError(f"gate_failure must be one of {list(GATE_FAILURES)}, "
                             f"got {gate_failure!r}")
        if linearisation not in LINEARISATIONS:
            raise ValueError(f"linearisation must be one of {list(LINEARISATIONS)}, "
                             f"got {linearisation!r}")
        if loop_closure not in LOOP_CLOSURES:
            raise ValueError(f"loop_closure must be one of {list(LOOP_CLOSURES)}, "
                             f"got {loop_closure!r}")
        if max_heading_std is not None:
            check_positive("max_heading_std", max_heading_std, maximum=math.pi)
        check_positive("loop_closure_time", loop_closure_time, allow_zero=True, maximum=1e7)
        # the local filter gets the noise models themselves (it removes their means and
        # samples / weights with them); the hybrid passes u and z through untouched
        common = dict(vehicle=self.vehicle) | (
            {"motion_noise": self.motion_noise} if self.motion_noise is not None
            else {"motion_noise_cov": self.motion_noise_cov}) | (
            {"sensor_noise": self.sensor_noise} if self.sensor_noise is not None
            else {"sensor_noise_cov": self.sensor_noise_cov})
        self.footprint = SensorFootprint(max_range, fov_deg, max_detections)
        lopts = dict(n_particles=n_particles, **self.footprint.options(),
                     association="known" if association == "known" else "ml",
                     spread_correction=spread_correction)
        lopts.update(local_options or {})
        self.local: FastSLAM = LOCAL_FILTERS[local](**common, **lopts)
        # the global filter is fed only fused submaps, whose landmarks the particles
        # already confirmed: no track management of its own
        gopts = dict(association=association, **self.footprint.options(),
                     track_management=False)
        gopts.update(global_options or {})
        self.global_: GaussianSLAM = self.global_cls(**common, **gopts)
        self.n_particles = self.local.n_particles
        self.submap_steps = int(submap_steps)
        self.submap_distance = submap_distance
        self.min_ess = float(min_ess)
        self.max_spread = max_spread
        self.fusion_gate = float(fusion_gate)
        self.gate_failure = gate_failure
        self.max_heading_std = None if max_heading_std is None else float(max_heading_std)
        self.loop_closure_time = float(loop_closure_time)
        self.linearisation = linearisation
        self.loop_closure = loop_closure
        self.fusion: FusionForm = self._fusion_form()

    def _fusion_form(self) -> FusionForm:
        """How submaps are fused (HybridSLAM: linearised)."""
        return LinearFusion(self.linearisation)

    # ------------------------------------------------------------------ cycle

    def _reset(self, pose0: np.ndarray, cov0: np.ndarray) -> None:
        self._map_cache = None
        self.global_.reset(pose0, cov0)
        self.time = 0.0
        self._last_seen: dict[int, float] = {}
        self.fusion_positions: list[np.ndarray] = []
        self.last_fusion: dict | None = None
        for key in ("fusions", "fused", "fusion_rejected", "fusion_forced", "fusion_new",
                    "loop_closures", "fusion_nis_dof"):
            self.counters[key] = 0
        self.counters["fusion_nis"] = 0.0
        self._start_submap()

    def _start_submap(self) -> None:
        # a fusion ends the scan's update: keep that scan's local innovation
        self.last_innovation = self.local.last_innovation
        self.local.reset(np.zeros(3), seed=int(self.rng.integers(2**31 - 1)))
        self._steps = 0
        self._distance = 0.0

    def _predict(self, u: np.ndarray, dt: float) -> None:
        self.local.predict(u, dt)
        self._steps += 1
        self._distance += abs(float(u[0])) * dt
        self.time += dt

    def _update(self, z: np.ndarray, ids: np.ndarray | None) -> None:
        self.last_innovation = None
        self.local.update(z, ids)
        self.last_association = self.local.last_association
        if ids is not None:
            self.counters["rejected"] += int(np.sum(ids < 0))
        if self._submap_done():
            self.fuse()

    @property
    def last_innovation(self):
        """The local filter's last innovation (range and bearing do not depend on the
        frame: the submap's own, its origin certain); ``counters["fusion_nis"]`` scores
        the joining. Read through, so an update does not compute it."""
        local = getattr(self, "local", None)
        inn = None if local is None else local.last_innovation
        return inn if inn is not None else getattr(self, "_fused_innovation", None)

    @last_innovation.setter
    def last_innovation(self, value) -> None:
        # the innovation the hybrid holds itself: a fusing scan's (the local filter
        # restarts); the base class's reset clears it
        self._fused_innovation = value

    def _submap_done(self) -> bool:
        if self._steps >= self.submap_steps:
            return True
        if self.submap_distance is not None and self._distance >= self.submap_distance:
            return True
        if self.local.last_ess < self.min_ess * self.n_particles:
            return True
        if self.max_heading_std is not None:
            _, cov = self.local.pose_moments()
            if cov[2, 2] > self.max_heading_std**2:
                return True
        if self.max_spread is not None:
            spread = np.sqrt(np.trace(np.cov(self.local.poses[:, :2].T,
                                              aweights=self.local.weights)))
            if spread > self.max_spread:
                return True
        return False

    def fuse(self) -> FusionResult:
        """End the current submap now: fuse it into the global map and start a new one."""
        self._require_reset()
        x_l, P_l, labels = self.local.posterior_gaussian()
        g = self.global_
        known = self.association == "known"
        common = dict(form=self.fusion, gate=self.fusion_gate,
                      association="ids" if known else self.association,
                      gate_accept=g.gate_accept, gate_new=g.gate_new, next_id=g.next_id,
                      jcbb_confidence=g.jcbb_confidence, jcbb_max_nodes=g.jcbb_max_nodes)
        if self.loop_closure == "select":
            res = select_submap(g.x, g.P, g.ids, x_l, P_l, labels, self.rng, **common)
        else:
            res = fuse_submap(g.x, g.P, g.ids, x_l, P_l, labels,
                              gate_failure=self.gate_failure, **common)
        g.set_state(res.x, res.P, res.ids, next_id=None if known else g.next_id + res.new)
        # loop closures: fused landmarks not seen for loop_closure_time seconds
        closures = 0
        for lid in res.matched_ids.tolist():
            last = self._last_seen.get(lid)
            if last is not None and self.time - last > self.loop_closure_time:
                closures += 1
        for lid in np.concatenate([res.matched_ids, res.ids[len(res.ids) - res.new:]]).tolist():
            self._last_seen[int(lid)] = self.time
        c = self.counters
        c["fusions"] += 1
        c["fused"] += res.fused
        c["fusion_rejected"] += res.rejected
        c["fusion_forced"] += len(res.forced_ids)
        c["fusion_new"] += res.new
        c["new_landmarks"] += res.new
        c["associated"] += res.fused
        c["loop_closures"] += closures
        c["fusion_nis"] += res.nis
        if self.loop_closure == "join":  # a selection applies no constraint
            c["fusion_nis_dof"] += 2 * res.fused
        else:
            c["fusion_selected"] = c.get("fusion_selected", 0) + len(res.selected_ids)
        self.last_fusion = dict(index=c["fusions"], time=self.time, fused=res.fused,
                                rejected=res.rejected, new=res.new, loop_closures=closures,
                                nis=res.nis,
                                nis_dof=2 * res.fused if self.loop_closure == "join" else 0,
                                forced_ids=res.forced_ids.tolist())
        self.fusion_positions.append(res.x[:2].copy())
        self._start_submap()
        return res

    # ------------------------------------------------------------------ belief

    def _belief(self) -> Belief:
        g = self.global_
        xo, poo = g.x[:3], g.P[:3, :3]
        w = self.local.weights
        v_mean, v_cov = self.local.pose_moments(w)
        ja, jb = compose_pose_jacobians(xo, v_mean)
        pose = compose_pose(xo, v_mean)
        cov = ja @ poo @ ja.T + jb @ v_cov @ jb.T
        # the map part changes only with an update or the global map, not with a
        # prediction: computed once per update (the key covers the global state too)
        key = (self.counters["updates"], self.counters["fusions"], g.x.tobytes(),
               g.P.diagonal().tobytes())
        if self._map_cache is None or self._map_cache[0] != key:
            self._map_cache = (key, self._map_estimate(xo, poo, w))
        ids, means, covs = (a.copy() for a in self._map_cache[1])
        particles = compose_pose(xo, self.local.poses)
        return Belief(
            pose_mean=pose, pose_cov=0.5 * (cov + cov.T), landmark_ids=ids,
            landmark_means=means, landmark_covs=covs, joint_cov=None,
            particle_poses=particles, particle_weights=w, ess=self.local.last_ess,
            counters={**self.counters, "submap_steps": self._steps},
        )

    def _map_estimate(self, xo: np.ndarray, poo: np.ndarray, w: np.ndarray):
        """The global map plus, under known association, the submap's landmarks the
        global map does not have yet (composed onto the submap's origin)."""
        g = self.global_
        ids, means, covs = g.ids, *g.landmark_blocks()
        if self.association == "known" and self.local.n_slots:
            l_ids, l_means, l_covs = self.local.landmark_estimate(w)
            fresh = ~np.isin(l_ids, ids)
            if fresh.any():
                lm = l_means[fresh]
                pa, pp = compose_point_jacobians(xo, lm)
                ids = np.concatenate([ids, l_ids[fresh]])
                means = np.concatenate([means, compose_point(xo, lm)])
                covs = np.concatenate([covs, pa @ poo @ np.swapaxes(pa, 1, 2)
                                       + pp @ l_covs[fresh] @ np.swapaxes(pp, 1, 2)])
        return np.asarray(ids), means, covs


class UnscentedHybridSLAM(HybridSLAM):
    """Global UKF-SLAM map + local FastSLAM 2.0 submaps, fused with the unscented
    transform (Unscented HybridSLAM, thesis §3.4). Options as :class:`HybridSLAM`;
    ``global_options`` may choose ``sigma_points="cdkf"``.

    Example:
        >>> import numpy as np
        >>> from filters import UnscentedHybridSLAM
        >>> f = UnscentedHybridSLAM(n_particles=20, submap_steps=4)
        >>> f.reset(np.zeros(3), seed=0)
        >>> for _ in range(4):
        ...     f.predict([2.0, 0.0], 0.025)
        >>> f.update(np.array([[10.0, 0.2]]), ids=[5])
        >>> f.belief().counters["fusions"], f.belief().landmark_ids.tolist()
        (1, [5])
    """

    global_cls = UKFSLAM
    default_local = "fastslam2"

    def _fusion_form(self) -> FusionForm:
        """Unscented fusion with the global UKF's own sigma-point rule."""
        return UnscentedFusion(self.global_.rule, self.linearisation)
