"""What the machine's camera sees, as flat-shaded polygons and lines in the image.

The camera sits on the machine (:class:`CameraSettings`: its mount in ``base_link``, looking
forward and ``pitch_rad`` down, a pinhole of ``hfov_rad``); the scene is built from the model's
own geometry (the arm links as the URDF's boxes, from the joint angles by
:meth:`~excavator_plant.arm_model.ArmModel.points`), the base pose, the ground (the soil's
surface, ``z = 0`` in ``odom``) with a 1 m grid, the soil the bucket has cut (the tip's track
while it is below the ground line) and the mission's waypoints as survey stakes. Parts below the
ground are hidden, as a submerged bucket is. :func:`frame_scene` gives what any renderer draws:
polygons (image vertices, colour, depth) far to near, and lines.

Frames: ``odom`` (x, y, z up), ``base_link`` (x forward, y left), the camera body (x along the
view), and its optical frame (REP 103: z along the view, x right, y down), in which the
intrinsics of :class:`Intrinsics` apply.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np

from excavator_common.params import require_finite, require_positive
from excavator_plant.arm_model import ArmModel, ArmParams, SoilParams
from excavator_plant.base_model import BaseParams
from excavator_plant.robot_description import ARM_LINK_THICKNESS_M, arm_mount_height_m

Colour = tuple[int, int, int]
SKY: Colour = (150, 185, 215)
GROUND: Colour = (156, 128, 92)
GRID: Colour = (120, 96, 66)
CUT: Colour = (92, 70, 48)
ARM: Colour = (236, 180, 30)
STAKE: Colour = (240, 240, 235)
FLAG: Colour = (30, 110, 220)
NEAR_M = 0.05                 # the near clipping plane [m]
GROUND_HALF_M = 500.0         # the ground square around the camera [m]
GRID_HALF_M = 15              # grid lines out to this far from the camera [m]
STAKE_RANGE_M = 60.0          # stakes further away are not drawn
STAKE_SIZE_M = (0.1, 1.5)     # stake width and height [m]
TRACK_POINTS = 400            # points of the bucket's track in the soil kept
LIGHT = np.array([0.3, 0.4, 1.0]) / np.linalg.norm([0.3, 0.4, 1.0])


RENDERERS = ("raster", "vtk", "sized")   # 'sized': frames of the size model's bytes, for campaigns


class CameraError(ValueError):
    """A camera setting out of range; the text names it."""


@dataclass(frozen=True)
class CameraSettings:
    """The camera [Hz, px, rad, m, JPEG quality 1-100]: rate, image size, field of view, its mount
    on ``base_link`` (x forward, y left, z up; the cab left of the boom) and the encoder."""

    enabled: bool = True          # false: no frames (the node idles, a batch run has no camera)
    rate_hz: float = 10.0
    width_px: int = 320
    height_px: int = 240
    hfov_rad: float = 1.6
    mount_x_m: float = -0.8
    mount_y_m: float = 1.0
    mount_z_m: float = 2.3
    pitch_rad: float = 0.35       # looking down by this much
    yaw_rad: float = 0.0          # looking left of forward by this much
    jpeg_quality: int = 70
    renderer: str = "raster"      # 'raster' (Pillow), 'vtk' (VTK offscreen, if installed) or 'sized' (no image)

    def __post_init__(self) -> None:
        require_positive(self, "rate_hz", "hfov_rad")
        require_finite(self, "mount_x_m", "mount_y_m", "mount_z_m", "pitch_rad", "yaw_rad")
        if self.rate_hz > 60.0:
            raise CameraError(f"rate_hz must be in (0, 60], got {self.rate_hz!r}")
        for name, low, high in (("width_px", 16, 1920), ("height_px", 16, 1080), ("jpeg_quality", 1, 100)):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or not low <= value <= high:
                raise CameraError(f"{name} must be an integer in {low}..{high}, got {value!r}")
        if not self.hfov_rad < 3.0:
            raise CameraError(f"hfov_rad must be in (0, 3.0), got {self.hfov_rad!r}")
        if abs(self.pitch_rad) >= math.pi / 2:
            raise CameraError(f"pitch_rad must be within +/- pi/2, got {self.pitch_rad!r}")
        if self.renderer not in RENDERERS:
            raise CameraError(f"renderer must be one of {', '.join(RENDERERS)}, got {self.renderer!r}")

    @property
    def intrinsics(self) -> Intrinsics:
        fx = self.width_px / 2.0 / math.tan(self.hfov_rad / 2.0)
        return Intrinsics(self.width_px, self.height_px, fx, fx, self.width_px / 2.0, self.height_px / 2.0)


@dataclass(frozen=True)
class Intrinsics:
    """A pinhole without distortion [px]: u = fx x / z + cx, v = fy y / z + cy (optical frame)."""

    width_px: int
    height_px: int
    fx: float
    fy: float
    cx: float
    cy: float


def _rz(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _ry(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


_BODY_TO_OPTICAL = np.array([[0.0, -1.0, 0.0], [0.0, 0.0, -1.0], [1.0, 0.0, 0.0]])


def camera_pose(settings: CameraSettings, base_pose: tuple[float, float, float],
                wheel_radius_m: float) -> tuple[np.ndarray, np.ndarray]:
    """(R, t): optical-frame coordinates of an ``odom`` point p are R (p - t)."""
    x, y, theta = base_pose
    base_rot = _rz(theta)
    mount = np.array([settings.mount_x_m, settings.mount_y_m, settings.mount_z_m])
    position = np.array([x, y, wheel_radius_m]) + base_rot @ mount
    body = base_rot @ _rz(settings.yaw_rad) @ _ry(settings.pitch_rad)      # camera body in odom
    return _BODY_TO_OPTICAL @ body.T, position


def _clip(poly: np.ndarray, axis: int, limit: float) -> np.ndarray:
    """Sutherland-Hodgman: the part of a polygon (n x 3) where coordinate ``axis`` >= ``limit``."""
    out = []
    n = len(poly)
    for i in range(n):
        a, b = poly[i], poly[(i + 1) % n]
        inside_a, inside_b = a[axis] >= limit, b[axis] >= limit
        if inside_a:
            out.append(a)
        if inside_a != inside_b:
            f = (limit - a[axis]) / (b[axis] - a[axis])
            out.append(a + f * (b - a))
    return np.array(out).reshape(-1, 3)


def _box(a: np.ndarray, b: np.ndarray, lateral: np.ndarray, width: float, height: float) -> list[np.ndarray]:
    """The six faces (4 x 3 each, counter-clockwise seen from outside) of a box from a to b."""
    axis = (b - a) / max(float(np.linalg.norm(b - a)), 1e-9)
    up = np.cross(axis, lateral)
    w, h = lateral * width / 2.0, up * height / 2.0
    c = [p + sw * w + sh * h for p in (a, b) for sw, sh in ((-1, -1), (1, -1), (1, 1), (-1, 1))]
    return [np.array([c[i] for i in face]) for face in
            ((0, 3, 2, 1), (4, 5, 6, 7), (0, 1, 5, 4), (2, 3, 7, 6), (1, 2, 6, 5), (3, 0, 4, 7))]


@dataclass
class Polygon:
    """A filled polygon of the image: vertices [px] (n x 2), colour, depth [m] for ordering."""

    points: np.ndarray
    colour: Colour
    depth: float


@dataclass
class Frame:
    """Everything one image shows, in drawing order: polygons far to near, then lines on the ground."""

    ground: list[Polygon]
    lines: list[tuple[np.ndarray, Colour]]
    solids: list[Polygon]


class MachineView:
    """The scene the camera sees, from the latest state it was given."""

    def __init__(self, settings: CameraSettings, arm: ArmParams, base: BaseParams, soil: SoilParams) -> None:
        self.settings = settings
        self.intrinsics = settings.intrinsics
        self.model = ArmModel(arm)
        self.wheel_radius_m = base.wheel_radius_m
        self.pivot_height_m = base.wheel_radius_m + arm_mount_height_m(base, soil)
        self.cut_width_m = soil.cut_width_m
        self.track: deque[np.ndarray] = deque(maxlen=TRACK_POINTS)

    def resize(self, width_px: int, height_px: int) -> None:
        """Draw frames of this size from now on (the field of view stays; the soil's track too)."""
        self.settings = replace(self.settings, width_px=width_px, height_px=height_px)
        self.intrinsics = self.settings.intrinsics

    # -- state ------------------------------------------------------------------------------------------
    def arm_points(self, base_pose: tuple[float, float, float], q: Sequence[float]) -> list[np.ndarray]:
        """O1..O4 in ``odom`` [m]."""
        x, y, theta = base_pose
        forward = np.array([math.cos(theta), math.sin(theta), 0.0])
        pivot = np.array([x, y, self.pivot_height_m])
        points = self.model.points(q)
        return [pivot] + [pivot + forward * p[0] + np.array([0.0, 0.0, p[1]]) for p in
                          (points["O2"], points["O3"], points["O4"])]

    def observe(self, base_pose: tuple[float, float, float], q: Sequence[float]) -> None:
        """The state at a sample: the tip below the ground cuts the soil (kept as its track)."""
        tip = self.arm_points(base_pose, q)[3]
        if tip[2] < 0.0 and (not self.track or float(np.linalg.norm(self.track[-1][:2] - tip[:2])) > 0.05):
            self.track.append(np.array([tip[0], tip[1], 0.0]))

    # -- projection ---------------------------------------------------------------------------------------
    def _project(self, rot: np.ndarray, position: np.ndarray, world: np.ndarray) -> tuple[np.ndarray, float] | None:
        """A world polygon in the image: its vertices [px] and mean depth, or None if behind the camera."""
        cam = (world - position) @ rot.T
        if (cam[:, 2] < NEAR_M).any():
            cam = _clip(cam, 2, NEAR_M)
            if len(cam) < 3:
                return None
        k = self.intrinsics
        z = cam[:, 2]
        return np.stack([k.fx * cam[:, 0] / z + k.cx, k.fy * cam[:, 1] / z + k.cy], axis=1), float(z.mean())

    def _segments(self, rot: np.ndarray, position: np.ndarray, ends: np.ndarray) -> np.ndarray:
        """Ground segments (n x 2 x 3, ``odom``) as image segments (m x 2 x 2 [px]): cut at the
        near plane and to the image (Liang-Barsky), so no line is drawn beyond it."""
        cam = (ends - position) @ rot.T
        cam = cam[(cam[:, :, 2] >= NEAR_M).any(axis=1)]
        a, b = cam[:, 0], cam[:, 1]
        dz = b[:, 2] - a[:, 2]
        cut = a + np.clip((NEAR_M - a[:, 2]) / np.where(dz != 0.0, dz, 1.0), 0.0, 1.0)[:, None] * (b - a)
        a, b = np.where((a[:, 2] < NEAR_M)[:, None], cut, a), np.where((b[:, 2] < NEAR_M)[:, None], cut, b)
        k = self.intrinsics
        pa = np.stack([k.fx * a[:, 0] / a[:, 2] + k.cx, k.fy * a[:, 1] / a[:, 2] + k.cy], axis=1)
        pb = np.stack([k.fx * b[:, 0] / b[:, 2] + k.cx, k.fy * b[:, 1] / b[:, 2] + k.cy], axis=1)
        d = pb - pa
        t0, t1 = np.zeros(len(pa)), np.ones(len(pa))
        for axis, high in ((0, k.width_px), (1, k.height_px)):
            for p_edge, q_edge in ((-d[:, axis], pa[:, axis]), (d[:, axis], high - pa[:, axis])):
                with np.errstate(divide="ignore", invalid="ignore"):
                    r = q_edge / p_edge
                outside = (p_edge == 0) & (q_edge < 0)
                t0 = np.where(p_edge < 0, np.maximum(t0, r), t0)
                t1 = np.where(p_edge > 0, np.minimum(t1, r), t1)
                t1 = np.where(outside, -1.0, t1)
        visible = t0 < t1
        return np.stack([pa + t0[:, None] * d, pa + t1[:, None] * d], axis=1)[visible]

    # -- the frame -----------------------------------------------------------------------------------------
    def frame(self, base_pose: tuple[float, float, float], q: Sequence[float],
              waypoints: Sequence[tuple[float, float]]) -> Frame:
        """What the camera sees with the machine at ``base_pose`` [m, m, rad] and the arm at ``q`` [rad]
        (no arm for ``q = ()``: no joint sample yet)."""
        rot, position = camera_pose(self.settings, base_pose, self.wheel_radius_m)
        cx, cy = float(position[0]), float(position[1])
        ground = []
        square = np.array([[cx - GROUND_HALF_M, cy - GROUND_HALF_M, 0.0], [cx + GROUND_HALF_M, cy - GROUND_HALF_M, 0.0],
                           [cx + GROUND_HALF_M, cy + GROUND_HALF_M, 0.0], [cx - GROUND_HALF_M, cy + GROUND_HALF_M, 0.0]])
        projected = self._project(rot, position, square)
        if projected is not None:
            ground.append(Polygon(projected[0], GROUND, projected[1]))
        theta = base_pose[2]
        lateral = np.array([-math.sin(theta), math.cos(theta), 0.0])
        half_cut = lateral * self.cut_width_m / 2.0
        track = list(self.track)
        for a, b in zip(track, track[1:]):
            if float(np.linalg.norm(a - b)) > 1.0:         # the bucket left the soil in between
                continue
            projected = self._project(rot, position, np.array([a - half_cut, b - half_cut, b + half_cut, a + half_cut]))
            if projected is not None:
                ground.append(Polygon(projected[0], CUT, projected[1]))
        x0, y0 = math.floor(cx), math.floor(cy)
        k = np.arange(-GRID_HALF_M, GRID_HALF_M + 1, dtype=float)
        lo, hi = np.full_like(k, -GRID_HALF_M), np.full_like(k, GRID_HALF_M)
        ends = np.concatenate([np.stack([np.stack([x0 + k, y0 + lo], 1), np.stack([x0 + k, y0 + hi], 1)], 1),
                               np.stack([np.stack([x0 + lo, y0 + k], 1), np.stack([x0 + hi, y0 + k], 1)], 1)])
        ends = np.concatenate([ends, np.zeros((*ends.shape[:2], 1))], axis=2)
        lines = [(segment, GRID) for segment in self._segments(rot, position, ends)]
        solids: list[Polygon] = []
        points = self.arm_points(base_pose, q) if len(q) == 3 else []
        for a, b in zip(points, points[1:]):
            self._solid(solids, rot, position, _box(a, b, lateral, ARM_LINK_THICKNESS_M, ARM_LINK_THICKNESS_M), ARM)
        for wx, wy in waypoints:
            if math.hypot(wx - cx, wy - cy) > STAKE_RANGE_M:
                continue
            foot = np.array([wx, wy, 0.0])
            top = foot + np.array([0.0, 0.0, STAKE_SIZE_M[1]])
            self._solid(solids, rot, position, _box(foot, top, lateral, STAKE_SIZE_M[0], STAKE_SIZE_M[0]), STAKE)
            self._solid(solids, rot, position, _box(top - np.array([0.0, 0.0, 0.25]), top, lateral, 0.3, 0.3), FLAG)
        solids.sort(key=lambda p: -p.depth)
        return Frame(ground, lines, solids)

    def _solid(self, out: list[Polygon], rot: np.ndarray, position: np.ndarray, faces: list[np.ndarray],
               colour: Colour) -> None:
        """The faces of a solid that face the camera, above the ground, shaded by the sun."""
        for face in faces:
            normal = np.cross(face[1] - face[0], face[2] - face[0])
            norm = float(np.linalg.norm(normal))
            if norm < 1e-12 or float(np.dot(normal, face.mean(axis=0) - position)) >= 0.0:
                continue                                    # seen from behind
            if (face[:, 2] < 0.0).any():
                face = _clip(face, 2, 0.0)                  # below the ground line: hidden
                if len(face) < 3:
                    continue
            projected = self._project(rot, position, face)
            if projected is None:
                continue
            light = 0.45 + 0.55 * max(0.0, float(np.dot(normal / norm, LIGHT)))
            out.append(Polygon(projected[0], (int(colour[0] * light), int(colour[1] * light), int(colour[2] * light)),
                               projected[1]))
