"""pygame drawing of a :class:`~uhs_gym.simulation.World`, kept apart from the simulation.

pygame is imported lazily (only when a frame is first drawn) so that a headless,
render-free environment never touches it. Filter wrappers add their own drawings as
:class:`RenderLayer` objects through ``env.unwrapped.set_render_layer(name, layer)``:
an estimated path, landmark covariance ellipses, particles and a pose marker.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

# colours (RGB); LANDMARK_COLOUR is what the pixel tests look for
BACKGROUND = (250, 250, 250)
LANDMARK_COLOUR = (20, 40, 200)
SEEN_LANDMARK_COLOUR = (0, 150, 220)
TRUE_PATH_COLOUR = (30, 160, 60)
ROBOT_COLOUR = (220, 30, 30)
FOOTPRINT_COLOUR = (255, 215, 150)
DETECTION_COLOUR = (255, 140, 0)
WAYPOINT_COLOUR = (170, 170, 170)


@dataclass
class RenderLayer:
    """Things a wrapper wants drawn on top of the world, in world coordinates [m].

    Attributes:
        path: ``(N, 2)`` polyline (e.g. the estimated path).
        points: ``(N, 2)`` dots (e.g. particle positions).
        ellipse_means / ellipse_covs: ``(M, 2)`` and ``(M, 2, 2)`` covariance ellipses
            drawn at ``nsigma``.
        pose: ``(3,)`` a pose marker (e.g. the estimated pose).
        color: RGB.
    """

    path: np.ndarray | None = None
    points: np.ndarray | None = None
    ellipse_means: np.ndarray | None = None
    ellipse_covs: np.ndarray | None = None
    pose: np.ndarray | None = None
    color: tuple[int, int, int] = (200, 0, 160)
    nsigma: float = 2.0
    point_radius: int = 1


def ellipse_points(means: np.ndarray, covs: np.ndarray, nsigma: float = 2.0,
                   n: int = 24) -> np.ndarray:
    """Outline points ``(M, n, 2)`` of the ``nsigma`` ellipses of 2-D Gaussians."""
    means = np.asarray(means, dtype=float).reshape(-1, 2)
    covs = np.asarray(covs, dtype=float).reshape(-1, 2, 2)
    w, v = np.linalg.eigh(0.5 * (covs + np.swapaxes(covs, -1, -2)))
    axes = v * np.sqrt(np.maximum(w, 0.0))[:, None, :]  # columns scaled by sqrt(eigenvalue)
    t = np.linspace(0.0, 2 * math.pi, n)
    circle = np.stack([np.cos(t), np.sin(t)], axis=0)  # (2, n)
    return means[:, None, :] + nsigma * np.einsum("mij,jn->mni", axes, circle)


class Renderer:
    """Draws the world into a pygame surface scaled to fit ``arena``.

    Args:
        arena: ``(xmin, xmax, ymin, ymax)`` [m].
        width: frame width in pixels; the height follows the arena's aspect ratio
            (between 160 and ``width`` pixels).
    """

    def __init__(self, arena: tuple[float, float, float, float], width: int = 640) -> None:
        xmin, xmax, ymin, ymax = arena
        ax, ay = xmax - xmin, ymax - ymin
        height = int(min(max(width * ay / ax, 160), width))
        self.size = (int(width), height)
        self.scale = min(width / ax, height / ay)
        # centre the arena in the frame
        self._ox = xmin - (width / self.scale - ax) / 2
        self._oy = ymin - (height / self.scale - ay) / 2
        self._pygame = None
        self._surface = None
        self._window = None
        self._clock = None
        self._font = None

    def __getstate__(self) -> dict:
        """Pickled without pygame's module, surfaces, window and font: they are rebuilt at
        the next frame (a pickled env renders again after unpickling)."""
        state = dict(self.__dict__)
        state.update(_pygame=None, _surface=None, _window=None, _clock=None, _font=None)
        return state

    def _init(self):
        if self._pygame is None:
            import pygame  # lazy: only rendering needs it

            self._pygame = pygame
            self._surface = pygame.Surface(self.size)
        return self._pygame

    def to_screen(self, xy: np.ndarray) -> np.ndarray:
        """World ``(..., 2)`` [m] to pixel coordinates ``(..., 2)`` (y up)."""
        xy = np.asarray(xy, dtype=float)
        px = (xy[..., 0] - self._ox) * self.scale
        py = self.size[1] - (xy[..., 1] - self._oy) * self.scale
        return np.stack([px, py], axis=-1)

    def draw(self, world, *, true_path: np.ndarray | None, waypoints: np.ndarray | None,
             detections: np.ndarray | None, seen: np.ndarray | None,
             layers: dict[str, RenderLayer], caption: str = "") -> None:
        """Draw one frame into the off-screen surface."""
        pg = self._init()
        surf = self._surface
        surf.fill(BACKGROUND)
        pose = (world.x, world.y, world.phi)
        self._draw_footprint(pg, surf, world, pose)
        if waypoints is not None and len(waypoints) > 1:
            pg.draw.lines(surf, WAYPOINT_COLOUR, False, self.to_screen(waypoints).tolist(), 1)
        if true_path is not None and len(true_path) > 1:
            pg.draw.lines(surf, TRUE_PATH_COLOUR, False, self.to_screen(true_path).tolist(), 2)
        lm_px = self.to_screen(world.landmarks)
        for k, (px, py) in enumerate(lm_px.tolist()):
            colour = SEEN_LANDMARK_COLOUR if seen is not None and seen[k] else LANDMARK_COLOUR
            pg.draw.rect(surf, colour, (int(px) - 2, int(py) - 2, 5, 5))
        if detections is not None and len(detections):
            origin = self.to_screen(np.array(pose[:2]))
            for end in self.to_screen(detections).tolist():
                pg.draw.line(surf, DETECTION_COLOUR, origin.tolist(), end, 1)
        for layer in layers.values():
            self._draw_layer(pg, surf, layer)
        self._draw_pose(pg, surf, pose, ROBOT_COLOUR)
        if caption:
            if self._font is None:
                pg.font.init()
                self._font = pg.font.Font(None, 18)
            surf.blit(self._font.render(caption, True, (0, 0, 0)), (6, 4))

    def _draw_footprint(self, pg, surf, world, pose) -> None:
        r = world.sensor.max_range * self.scale
        centre = self.to_screen(np.array(pose[:2]))
        if world.sensor.fov_deg >= 360.0:
            pg.draw.circle(surf, FOOTPRINT_COLOUR, centre.tolist(), max(int(r), 1), 1)
            return
        half = math.radians(world.sensor.fov_deg) / 2
        ang = pose[2] + np.linspace(-half, half, 25)
        rim = np.stack([pose[0] + world.sensor.max_range * np.cos(ang),
                        pose[1] + world.sensor.max_range * np.sin(ang)], axis=1)
        pts = [centre.tolist()] + self.to_screen(rim).tolist()
        pg.draw.polygon(surf, FOOTPRINT_COLOUR, pts, 1)

    def _draw_pose(self, pg, surf, pose, colour) -> None:
        size = max(6.0, min(12.0, 2.5 * self.scale))
        x, y, phi = pose
        c, s = math.cos(phi), math.sin(phi)
        tri = np.array([[x + c * size / self.scale, y + s * size / self.scale],
                        [x - (c * 0.6 - s * 0.5) * size / self.scale,
                         y - (s * 0.6 + c * 0.5) * size / self.scale],
                        [x - (c * 0.6 + s * 0.5) * size / self.scale,
                         y - (s * 0.6 - c * 0.5) * size / self.scale]])
        pg.draw.polygon(surf, colour, self.to_screen(tri).tolist())

    def _draw_layer(self, pg, surf, layer: RenderLayer) -> None:
        if layer.path is not None and len(layer.path) > 1:
            pg.draw.lines(surf, layer.color, False, self.to_screen(layer.path).tolist(), 1)
        if layer.points is not None:
            for px, py in self.to_screen(layer.points).tolist():
                pg.draw.circle(surf, layer.color, (int(px), int(py)), layer.point_radius)
        if layer.ellipse_means is not None and layer.ellipse_covs is not None and len(
                layer.ellipse_means):
            outlines = self.to_screen(ellipse_points(layer.ellipse_means, layer.ellipse_covs,
                                                     layer.nsigma))
            for outline in outlines.tolist():
                pg.draw.lines(surf, layer.color, True, outline, 1)
        if layer.pose is not None:
            self._draw_pose(pg, surf, tuple(float(v) for v in layer.pose), layer.color)

    def frame(self) -> np.ndarray:
        """The last drawn frame as an ``(H, W, 3)`` uint8 array."""
        pg = self._init()
        return np.ascontiguousarray(np.transpose(pg.surfarray.array3d(self._surface), (1, 0, 2)))

    def show(self, fps: int) -> None:
        """Blit the last frame to a window (``render_mode="human"``)."""
        pg = self._init()
        if self._window is None:
            pg.display.init()
            self._window = pg.display.set_mode(self.size)
            pg.display.set_caption("CarLikeSLAM-v0")
            self._clock = pg.time.Clock()
        pg.event.pump()
        self._window.blit(self._surface, (0, 0))
        pg.display.flip()
        self._clock.tick(fps)

    def save_png(self, path: str) -> None:
        """Write the last frame to ``path`` as PNG."""
        pg = self._init()
        pg.image.save(self._surface, str(path))

    def close(self) -> None:
        if self._window is not None:
            self._pygame.display.quit()
            self._window = None
