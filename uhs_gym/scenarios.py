"""Landmark fields and scenarios (DESIGN §5, thesis Chapter 5).

A :class:`Scenario` is data: landmark positions, a waypoint route, a start pose, a
cruise speed, sensor settings and the world's noise models. The thesis-derived presets
are generated from a seed with :func:`make_scenario`; any field can also be built from
your own arrays, ``Scenario(landmarks=..., waypoints=..., start_pose=...)``.

    >>> from uhs_gym.scenarios import make_scenario, list_scenarios
    >>> "loop" in list_scenarios()
    True
    >>> make_scenario("loop", seed=0).landmarks.shape
    (75, 2)
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np

from uhs_gym.models.noise import (
    Gaussian,
    NoiseModel,
    check_noise,
    default_motion_noise,
    default_sensor_noise,
)
from uhs_gym.models.sensor import SensorParams
from uhs_gym.routes import (
    arc_frame,
    band_landmarks,
    heading,
    polyline_length,
    rounded_rect,
    segment_distance,
    serpentine,
)
from uhs_gym.validation import as_float_array, check_int, check_positive

#: the largest coordinate a landmark, waypoint or start may have [m]: 1000 km, beyond any
#: field the laser and the float32 observation can resolve
MAX_COORDINATE = 1e6

@dataclass(frozen=True)
class Scenario:
    """A landmark field with a route to drive through it.

    Attributes:
        landmarks: ``(L, 2)`` landmark positions [m].
        waypoints: ``(W, 2)`` route points [m], visited in order.
        start_pose: ``(3,)`` initial ``(x, y, phi)`` [m, m, rad].
        name: label.
        closed: after the last waypoint the route returns to the first one.
        n_loops: how many times the route is driven.
        cruise_speed: encoder speed the waypoint controller drives at [m/s].
        sensor: laser settings (range, field of view, detection probability, clutter).
        max_detections: ``K_max``, detections per scan in the observation.
        motion_noise: noise on the odometry ``(v_e, alpha)`` the world reports.
        sensor_noise: noise on ``(range, bearing)`` the world reports.
        arena: ``(xmin, xmax, ymin, ymax)`` [m]; leaving it ends the episode.
            ``None`` = bounding box of landmarks and route with a margin.
        switch_distance: a waypoint counts as reached within this distance [m].
        time_budget: seconds the route may take; ``None`` = 1.3x the route time + 20 s.
        description: one line for the ``scenarios`` listing of the CLI.
    """

    landmarks: np.ndarray
    waypoints: np.ndarray
    start_pose: np.ndarray = field(default_factory=lambda: np.zeros(3))
    name: str = "custom"
    closed: bool = False
    n_loops: int = 1
    cruise_speed: float = 2.0
    sensor: SensorParams = field(default_factory=SensorParams)
    max_detections: int = 32
    motion_noise: NoiseModel = field(default_factory=default_motion_noise)
    sensor_noise: NoiseModel = field(default_factory=default_sensor_noise)
    arena: tuple[float, float, float, float] | None = None
    switch_distance: float = 1.0
    time_budget: float | None = None
    description: str = ""

    def __post_init__(self) -> None:
        lm = np.array(self.landmarks, dtype=float).reshape(-1, 2) if np.size(
            self.landmarks) == 0 else as_float_array("landmarks", self.landmarks, (None, 2))
        wp = as_float_array("waypoints", self.waypoints, (None, 2))
        if len(wp) < 1:
            raise ValueError("waypoints must hold at least one point, got shape (0, 2)")
        start = as_float_array("start_pose", self.start_pose, (3,))
        for name, arr in (("landmarks", lm), ("waypoints", wp), ("start_pose", start[:2])):
            if arr.size and float(np.abs(arr).max()) > MAX_COORDINATE:
                raise ValueError(f"{name} must lie within +-{MAX_COORDINATE:g} m of the origin, "
                                 f"got a coordinate of {float(np.abs(arr).max()):g} m")
        for arr in (lm, wp, start):
            arr.setflags(write=False)
        if len(lm) > 1:
            uniq, first, counts = np.unique(lm, axis=0, return_index=True, return_counts=True)
            if np.any(counts > 1):
                dup = uniq[counts > 1][0]
                idx = np.flatnonzero(np.all(lm == dup, axis=1)).tolist()
                raise ValueError(f"landmarks must be distinct points; landmarks {idx} are all "
                                 f"at {dup.tolist()}")
        object.__setattr__(self, "landmarks", lm)
        object.__setattr__(self, "waypoints", wp)
        object.__setattr__(self, "start_pose", start)
        check_int("n_loops", self.n_loops, minimum=1, maximum=10_000)
        check_int("max_detections", self.max_detections, minimum=1, maximum=10_000)
        check_positive("cruise_speed", self.cruise_speed, maximum=100.0)
        check_positive("switch_distance", self.switch_distance, maximum=1000.0)
        if not isinstance(self.sensor, SensorParams):
            raise ValueError(f"sensor must be a SensorParams, got {self.sensor!r}")
        check_noise("motion_noise", self.motion_noise)
        check_noise("sensor_noise", self.sensor_noise)
        if self.time_budget is not None:
            check_positive("time_budget", self.time_budget, maximum=1e7)
        if self.arena is None:
            pts = np.vstack([lm, wp, start[None, :2]])
            lo, hi = pts.min(axis=0), pts.max(axis=0)
            margin = 20.0
            arena = (lo[0] - margin, hi[0] + margin, lo[1] - margin, hi[1] + margin)
            object.__setattr__(self, "arena", tuple(float(v) for v in arena))
        else:
            arena = tuple(float(v) for v in self.arena)
            if len(arena) != 4 or not all(math.isfinite(v) and abs(v) <= 2 * MAX_COORDINATE
                                          for v in arena) or not (
                arena[0] < arena[1] and arena[2] < arena[3]
            ):
                raise ValueError(
                    f"arena must be (xmin, xmax, ymin, ymax) with xmin < xmax and ymin < ymax, "
                    f"got {self.arena!r}"
                )
            object.__setattr__(self, "arena", arena)
        xmin, xmax, ymin, ymax = self.arena
        if not (xmin < start[0] < xmax and ymin < start[1] < ymax):
            raise ValueError(f"start_pose {start.tolist()} lies outside the arena {self.arena}")

    @property
    def n_landmarks(self) -> int:
        return int(self.landmarks.shape[0])

    def route(self) -> np.ndarray:
        """All waypoints in driving order over ``n_loops`` laps, ``(K, 2)``."""
        lap = self.waypoints
        laps = [lap] * self.n_loops
        if self.closed:
            laps.append(lap[:1])
        return np.vstack(laps)

    @property
    def route_length(self) -> float:
        """Length of the polyline start -> route [m]."""
        pts = np.vstack([self.start_pose[None, :2], self.route()])
        return float(np.sum(np.hypot(*np.diff(pts, axis=0).T)))

    @property
    def budget_seconds(self) -> float:
        """Time the route may take [s]."""
        if self.time_budget is not None:
            return float(self.time_budget)
        return 1.3 * self.route_length / self.cruise_speed + 20.0

    @property
    def size(self) -> tuple[float, float]:
        """Width and height of the arena [m]."""
        xmin, xmax, ymin, ymax = self.arena
        return xmax - xmin, ymax - ymin

    def with_(self, **changes) -> Scenario:
        """A copy with some fields replaced (validated again)."""
        return replace(self, **changes)


# ----------------------------------------------------------------------------- presets

_PRESETS: dict[str, Callable[..., Scenario]] = {}


def _preset(fn: Callable[..., Scenario]) -> Callable[..., Scenario]:
    _PRESETS[fn.__name__] = fn
    return fn


@_preset
def corridor(seed: int = 0, n_landmarks: int = 1800, spacing: float = 5.0,
             half_width: float = 6.0, width: float | None = 500.0, lane_spacing: float = 20.0,
             amplitude: float = 60.0, wavelength: float = 900.0) -> Scenario:
    """A road of ``n_landmarks / 2 * spacing`` metres with landmarks lined up on both sides
    ``spacing`` metres apart (1800 landmarks, 5 m: the thesis' 4.5-km corridor, §5.1.2),
    100 m front laser (180 deg), 3 m/s.

    ``width`` [m] (default 500): the road winds to and fro in lanes ``lane_spacing`` metres
    apart inside a box ``width`` wide — the thesis' corridor figures (Figs 5.4a, 5.5a) hold
    the whole route inside about 500 x 180 m, so the laser sees the lanes beside its own.
    ``width=None``: one road running away in x, a sine of ``amplitude`` and ``wavelength``
    [m] that never returns."""
    check_int("n_landmarks", n_landmarks, minimum=2, maximum=100_000)
    check_positive("spacing", spacing, maximum=1000.0)
    check_positive("half_width", half_width, maximum=1000.0)
    rng = np.random.default_rng(seed)
    length = n_landmarks / 2 * spacing
    if width is None:
        # centreline as a dense polyline y = A sin(2 pi x / lambda), resampled by arc length
        x = np.linspace(0.0, length, int(length) + 1)
        centre = np.stack([x, amplitude * np.sin(2 * np.pi * x / wavelength)], axis=1)
        centre[:, 0] *= length / polyline_length(centre, False)  # arc length ``length``
        layout = "winding road"
    else:
        check_positive("lane_spacing", lane_spacing, maximum=1000.0)
        if not half_width < lane_spacing / 2:
            raise ValueError(f"half_width must be below lane_spacing / 2 = {lane_spacing / 2:g} "
                             f"m (the landmarks inside a turn), got {half_width!r}")
        check_positive("width", width, maximum=100_000.0)
        if not width > 2 * lane_spacing:
            raise ValueError(f"width must exceed 2 * lane_spacing = {2 * lane_spacing:g} m, "
                             f"got {width!r}")
        centre = serpentine(float(width), float(lane_spacing), length)
        layout = f"road to and fro, lanes {lane_spacing:g} m apart"
    n_side = n_landmarks // 2
    s = spacing * (np.arange(n_side) + 0.5)
    pts, normal = arc_frame(centre, False, s)
    jitter = rng.uniform(-0.5, 0.5, (2, n_side, 2))
    left = pts + half_width * normal + jitter[0]
    right = pts - half_width * normal + jitter[1]
    lms = np.vstack([left, right])
    if n_landmarks % 2:
        lms = np.vstack([lms, pts[-1:] + half_width * normal[-1:]])
    total = polyline_length(centre, False)
    wp_step = 25.0 if width is None else 5.0  # the turns need the denser route
    wps, _ = arc_frame(centre, False, np.arange(wp_step, total, wp_step))
    wps = np.vstack([wps, centre[-1:]])
    return Scenario(
        name="corridor", landmarks=lms, waypoints=wps,
        start_pose=np.array([0.0, 0.0, heading(centre[0], centre[1])]),
        cruise_speed=3.0, sensor=SensorParams(max_range=100.0, fov_deg=180.0),
        max_detections=64, switch_distance=2.0,
        description=f"{layout}, {n_landmarks} landmarks {spacing:g} m apart on both sides",
    )


@_preset
def dense_road(seed: int = 0, n_clumps: int = 36, per_clump: int = 12, min_spacing: float = 0.10,
               noise: str = "zero_motion") -> Scenario:
    """Road through a 500 x 500 m area sided by clumps of landmarks as close as 0.10 m
    (about 12 per metre where they stand), 200 m laser (§5.1.3). ``noise="zero_motion"``
    (default): motion noise 0, laser 0.1 m / 1 deg; ``noise="zero_sensor"``: the reverse —
    default motion noise and a noise-free laser, the sample-impoverishment setting;
    ``noise="default"``: the default motion and laser noise (the particle-count sweep,
    §5.1.4)."""
    check_int("n_clumps", n_clumps, minimum=1, maximum=10_000)
    check_int("per_clump", per_clump, minimum=1, maximum=1000)
    if noise not in ("zero_motion", "zero_sensor", "default"):
        raise ValueError(f"noise must be one of ['zero_motion', 'zero_sensor', 'default'], "
                         f"got {noise!r}")
    rng = np.random.default_rng(seed)
    wps = np.array([[20, 20], [150, 60], [260, 40], [400, 120], [460, 260], [380, 400],
                    [230, 460], [90, 400], [40, 250]], dtype=float)
    length = polyline_length(wps, False)
    s_centres = np.linspace(0.08, 0.96, n_clumps) * length
    side = np.where(np.arange(n_clumps) % 2 == 0, 1.0, -1.0)
    offs = (np.arange(per_clump) - (per_clump - 1) / 2) * min_spacing
    s_all = (s_centres[:, None] + offs[None, :]).ravel()
    pts, normal = arc_frame(wps, False, s_all)
    lateral = 5.0 + rng.uniform(-0.05, 0.05, len(s_all))
    lms = pts + (np.repeat(side, per_clump) * lateral)[:, None] * normal
    if noise == "zero_motion":
        motion, sensor = Gaussian(np.zeros(2)), default_sensor_noise()
    elif noise == "default":
        motion, sensor = default_motion_noise(), default_sensor_noise()
    else:
        motion, sensor = default_motion_noise(), Gaussian(np.zeros(2))
    return Scenario(
        name="dense_road", landmarks=lms, waypoints=wps[1:],
        start_pose=np.array([wps[0, 0], wps[0, 1], heading(wps[0], wps[1])]),
        cruise_speed=2.0, sensor=SensorParams(max_range=200.0, fov_deg=180.0),
        max_detections=128, motion_noise=motion, sensor_noise=sensor, switch_distance=3.0,
        arena=(-50.0, 550.0, -50.0, 550.0),
        description=f"road with {n_clumps} clumps of {per_clump} landmarks "
                    f"{min_spacing:g} m apart ({noise})",
    )


def _loop_scenario(name: str, seed: int, width: float, height: float, n_landmarks: int,
                   cx: float = 0.0, cy: float = 0.0, n_loops: int = 1, speed: float = 2.0,
                   max_range: float = 30.0, max_detections: int = 64, description: str = "",
                   min_offset: float = 3.0, max_offset: float = 10.0) -> Scenario:
    rng = np.random.default_rng(seed)
    radius = min(10.0, width / 5, height / 5)
    wps = rounded_rect(cx, cy, width, height, radius)
    lms = band_landmarks(rng, wps, True, n_landmarks, min_offset, max_offset)
    return Scenario(
        name=name, landmarks=lms, waypoints=wps, closed=True, n_loops=n_loops,
        start_pose=np.array([wps[0, 0], wps[0, 1], 0.0]), cruise_speed=speed,
        sensor=SensorParams(max_range=max_range), max_detections=max_detections,
        switch_distance=2.0, description=description,
    )


@_preset
def loop(seed: int = 0, n_landmarks: int = 75) -> Scenario:
    """Closed counter-clockwise loop of about 80 x 70 m with 75 landmarks, 2 m/s (§5.2)."""
    check_int("n_landmarks", n_landmarks, minimum=1, maximum=100_000)
    return _loop_scenario("loop", seed, 80.0, 70.0, n_landmarks,
                          description=f"80 x 70 m loop, {n_landmarks} landmarks, 30 m range")


@_preset
def loop_size(seed: int = 0, side: float = 100.0, density: float = 0.25) -> Scenario:
    """Square loop of side ``side`` metres; ``density`` landmarks per metre of route in a
    band 3–10 m either side, so larger loops keep the same landmark density (§5.2.2)."""
    check_positive("side", side, maximum=1e4)
    check_positive("density", density, maximum=100.0)
    if side < 20.0:
        raise ValueError(f"side must be >= 20 m (the car's turning circle), got {side!r}")
    perimeter = 4 * side
    n = max(1, int(round(density * perimeter)))
    return _loop_scenario("loop_size", seed, side, side, n,
                          description=f"square loop of side {side:g} m, {n} landmarks")


@_preset
def loop_area(seed: int = 0, area: float = 1000.0, per_m2: float = 1.0,
              max_range: float = 4.0, clearance: float = 2.5) -> Scenario:
    """The thesis' loop-size field (§5.2.2, Fig. 5.21): ``area`` m² square with
    ``per_m2`` landmarks per m² at random points of it (the thesis: 100 in 100 m², +100
    per +100 m²; none within ``clearance`` [m] of the road) and a square loop 2 m inside
    its edge. The car's turning circle needs a
    loop side of 20 m, so ``area`` >= 576 m² (a 24-m field). The thesis does not state
    the laser; at 1 landmark per m² a 4-m, 180° one sees about 25 at a time."""
    check_positive("area", area, maximum=1e8)
    check_positive("per_m2", per_m2, maximum=100.0)
    side = math.sqrt(area)
    if side - 4.0 < 20.0:
        raise ValueError(f"area must be >= 576 m² (a loop side of 20 m, the car's turning "
                         f"circle), got {area!r}")
    n = max(1, int(round(per_m2 * area)))
    rng = np.random.default_rng(seed)
    route = side - 4.0
    wps = rounded_rect(0.0, 0.0, route, route, min(10.0, route / 5))
    # at random points of the field, but clear of the road (the car would hit them)
    length = polyline_length(wps, True)
    road, _ = arc_frame(wps, True, np.arange(0.0, length, 0.25))
    lms = np.empty((0, 2))
    while len(lms) < n:
        cand = rng.uniform(-side / 2, side / 2, (2 * n, 2))
        d2 = ((cand[:, None, :] - road[None, :, :]) ** 2).sum(-1).min(axis=1)
        lms = np.vstack([lms, cand[d2 >= clearance**2]])
    lms = lms[:n]
    return Scenario(
        name="loop_area", landmarks=lms, waypoints=wps, closed=True, n_loops=1,
        start_pose=np.array([wps[0, 0], wps[0, 1], 0.0]), cruise_speed=2.0,
        sensor=SensorParams(max_range=max_range, fov_deg=180.0), max_detections=48,
        switch_distance=2.0,
        description=f"{area:g} m² field, {n} landmarks at random, {max_range:g} m / 180° laser")


@_preset
def clusters(seed: int = 0, n_clusters: int = 6, per_cluster: int = 3,
             cluster_radius: float = 1.5) -> Scenario:
    """A few landmarks in small groups beside a 40 x 30 m loop starting at (0, 0), 10 m
    range (§5.3.2)."""
    check_int("n_clusters", n_clusters, minimum=1, maximum=10_000)
    check_int("per_cluster", per_cluster, minimum=1, maximum=1000)
    check_positive("cluster_radius", cluster_radius, maximum=1000.0)
    rng = np.random.default_rng(seed)
    wps = rounded_rect(0.0, 15.0, 40.0, 30.0, 6.0, step=5.0)
    length = polyline_length(wps, True)
    s = (np.arange(n_clusters) + 0.5) / n_clusters * length
    pts, normal = arc_frame(wps, True, s)
    side = np.where(np.arange(n_clusters) % 2 == 0, 1.0, -1.0)
    centres = pts + (side * (4.0 + cluster_radius))[:, None] * normal
    ang = rng.uniform(0, 2 * np.pi, (n_clusters, per_cluster))
    rad = cluster_radius * np.sqrt(rng.uniform(0, 1, (n_clusters, per_cluster)))
    lms = (centres[:, None, :] + np.stack([rad * np.cos(ang), rad * np.sin(ang)], -1))
    return Scenario(
        name="clusters", landmarks=lms.reshape(-1, 2), waypoints=wps, closed=True,
        start_pose=np.array([0.0, 0.0, 0.0]), cruise_speed=2.0,
        sensor=SensorParams(max_range=10.0), max_detections=16, switch_distance=1.5,
        description=f"{n_clusters} groups of {per_cluster} landmarks, 10 m range",
    )


def _wall(p0, p1, spacing: float) -> np.ndarray:
    n = max(1, int(round(math.dist(p0, p1) / spacing)))
    t = np.arange(n) / n
    return np.asarray(p0) + t[:, None] * (np.asarray(p1) - np.asarray(p0))


@_preset
def domestic(seed: int = 0, spacing: float = 1.0) -> Scenario:
    """50 x 50 m room whose walls, and the edges of a central block, are made of landmarks
    about ``spacing`` m apart; start (11, 29), 13 waypoints round the block, 20 m range,
    1.5 m/s (§5.3.3)."""
    check_positive("spacing", spacing, maximum=1000.0)
    rng = np.random.default_rng(seed)
    room = [(0, 0), (50, 0), (50, 50), (0, 50)]
    block = [(20, 19), (30, 19), (30, 35), (20, 35)]
    walls = [_wall(p, q, spacing) for poly in (room, block)
             for p, q in zip(poly, poly[1:] + poly[:1], strict=False)]
    lms = np.vstack(walls) + rng.uniform(-0.05, 0.05, (sum(len(w) for w in walls), 2))
    # 12 waypoints on an ellipse round the block, counter-clockwise from the west side,
    # then back to the start: 13 in all
    theta = math.pi + 2 * math.pi * np.arange(1, 13) / 13
    ring = np.stack([25 + 14 * np.cos(theta), 27 + 16 * np.sin(theta)], axis=1)
    wps = np.vstack([ring, [[11.0, 29.0]]])
    return Scenario(
        name="domestic", landmarks=lms, waypoints=wps,
        start_pose=np.array([11.0, 29.0, -math.pi / 2]), cruise_speed=1.5,
        sensor=SensorParams(max_range=20.0), max_detections=128, switch_distance=1.5,
        arena=(-1.0, 51.0, -1.0, 51.0),
        description="50 x 50 m room, walls of landmarks 1 m apart, 13 waypoints",
    )


def _grid_route_scenario(name: str, lms: np.ndarray, description: str) -> Scenario:
    wps = rounded_rect(0.0, 0.0, 40.0, 40.0, 5.0, step=5.0)
    return Scenario(
        name=name, landmarks=lms, waypoints=wps, closed=True,
        start_pose=np.array([0.0, -20.0, 0.0]), cruise_speed=2.0,
        sensor=SensorParams(max_range=20.0), max_detections=32, switch_distance=1.5,
        arena=(-50.0, 50.0, -50.0, 50.0), description=description,
    )


@_preset
def uniform(seed: int = 0, n_per_side: int = 8, spacing: float = 10.0) -> Scenario:
    """``n_per_side`` x ``n_per_side`` landmarks (64) on a grid, 40 x 40 m square route
    between the rows (§5.4)."""
    check_int("n_per_side", n_per_side, minimum=1, maximum=300)
    check_positive("spacing", spacing, maximum=1000.0)
    c = (np.arange(n_per_side) - (n_per_side - 1) / 2) * spacing
    gx, gy = np.meshgrid(c, c)
    lms = np.stack([gx.ravel(), gy.ravel()], axis=1)
    return _grid_route_scenario("uniform", lms, f"{lms.shape[0]} landmarks on a "
                                f"{spacing:g} m grid")


@_preset
def random(seed: int = 0, n_landmarks: int = 64, half_size: float = 40.0) -> Scenario:
    """``n_landmarks`` uniformly random in a ``2 half_size`` square on the same route as
    ``uniform``, kept at least 3 m from the route (§5.4)."""
    check_int("n_landmarks", n_landmarks, minimum=1, maximum=100_000)
    check_positive("half_size", half_size, maximum=5000.0)
    rng = np.random.default_rng(seed)
    wps = rounded_rect(0.0, 0.0, 40.0, 40.0, 5.0, step=5.0)
    out = np.empty((0, 2))
    while len(out) < n_landmarks:
        cand = rng.uniform(-half_size, half_size, (2 * n_landmarks, 2))
        out = np.vstack([out, cand[segment_distance(cand, wps, True) >= 3.0]])
    scen = _grid_route_scenario("random", out[:n_landmarks],
                                f"{n_landmarks} landmarks uniformly at random")
    if half_size > 45.0:
        scen = scen.with_(arena=(-half_size - 10, half_size + 10, -half_size - 10, half_size + 10))
    return scen


@_preset
def double_loop(seed: int = 0, n_landmarks: int = 94) -> Scenario:
    """Two counter-clockwise laps of an 80 x 80 m loop inside a 100 x 100 m area, start
    (0, 0), 94 landmarks, 3.5 m/s (§5.4.2.2)."""
    check_int("n_landmarks", n_landmarks, minimum=1, maximum=100_000)
    return _loop_scenario("double_loop", seed, 80.0, 80.0, n_landmarks, cx=0.0, cy=40.0,
                          n_loops=2, speed=3.5, max_offset=10.0,
                          description=f"two laps of an 80 x 80 m loop, {n_landmarks} landmarks")


def list_scenarios() -> list[str]:
    """Names of the registered presets."""
    return sorted(_PRESETS)


def register_scenario(name: str, factory: Callable[..., Scenario]) -> None:
    """Add a preset: ``factory(seed=..., **kwargs) -> Scenario``."""
    if not callable(factory):
        raise ValueError(f"factory must be callable, got {factory!r}")
    _PRESETS[name] = factory


def make_scenario(name: str | Scenario, seed: int = 0, **kwargs) -> Scenario:
    """Build a preset by name (its keyword arguments are the preset's own parameters).

    A :class:`Scenario` passed in is returned unchanged (``kwargs`` must then be empty).
    """
    if isinstance(name, Scenario):
        if kwargs:
            raise ValueError(f"scenario_kwargs {sorted(kwargs)} given with a Scenario object")
        return name
    if name not in _PRESETS:
        raise ValueError(f"scenario must be one of {list_scenarios()} or a Scenario, got {name!r}")
    try:
        return _PRESETS[name](seed=seed, **kwargs)
    except TypeError as exc:
        raise ValueError(f"bad scenario_kwargs for {name!r}: {exc}") from exc
