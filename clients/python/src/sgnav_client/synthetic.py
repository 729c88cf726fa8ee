"""A synthetic box room rendered with numpy, for examples, smoke tests and benchmarks.

:class:`BoxRoom` is a rectangular room (walls of ``wall_height_m``) with axis-aligned
boxes standing on the floor; :meth:`BoxRoom.render` ray-casts a level pinhole camera
into it (z-depth in metres and the id of the box each pixel sees) and
:meth:`BoxRoom.detections` turns the visible boxes into perfect detections (box and
mask). :class:`Robot` executes the server's discrete actions and refuses forward
steps into walls or boxes. World frame z-up, metres, as the server's.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from ._rotation import level_camera, xyzw_from_matrix
from .types import Camera, Detection, Pose

Vec3 = tuple[float, float, float]


@dataclass(frozen=True)
class Box:
    """An axis-aligned box ``min_m``..``max_m`` labelled ``label``."""

    label: str
    min_m: Vec3
    max_m: Vec3


@dataclass(frozen=True)
class Intrinsics:
    """Pinhole intrinsics as the server derives them from a :class:`Camera`:
    ``fx = (width / 2) / tan(hfov / 2)``, ``fy = fx``, centre ``((w-1)/2, (h-1)/2)``."""

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float

    @classmethod
    def of(cls, camera: Camera) -> Intrinsics:
        if camera.fx is not None:
            fx = camera.fx
        elif camera.hfov_deg is not None:
            fx = (camera.width / 2.0) / math.tan(math.radians(camera.hfov_deg) / 2.0)
        else:
            raise ValueError("the camera needs hfov_deg or fx")
        return cls(
            width=camera.width,
            height=camera.height,
            fx=fx,
            fy=camera.fy if camera.fy is not None else fx,
            cx=camera.cx if camera.cx is not None else (camera.width - 1) / 2.0,
            cy=camera.cy if camera.cy is not None else (camera.height - 1) / 2.0,
        )


@dataclass(frozen=True)
class BoxRoom:
    """A room spanning ``min_xy_m``..``max_xy_m`` with ``boxes`` in it."""

    min_xy_m: tuple[float, float] = (-3.0, -2.5)
    max_xy_m: tuple[float, float] = (3.0, 2.5)
    wall_height_m: float = 2.5
    boxes: tuple[Box, ...] = (
        Box("table", (-0.6, -0.4, 0.0), (0.6, 0.4, 0.75)),
        Box("bed", (1.8, 0.8, 0.0), (3.0, 2.5, 0.6)),
    )

    def render(
        self, camera: Camera, pose: Pose, *, max_range_m: float = 10.0
    ) -> tuple[npt.NDArray[np.float32], npt.NDArray[np.int32]]:
        """``(depth, instance)``, both ``(height, width)``: z-depth in metres (0 where
        nothing is hit within ``max_range_m``) and ``index into boxes + 1`` per pixel
        (0 for floor, walls and nothing)."""
        k = Intrinsics.of(camera)
        v, u = np.mgrid[0 : k.height, 0 : k.width].astype(np.float64)
        rays_cam = np.stack([(u - k.cx) / k.fx, (v - k.cy) / k.fy, np.ones_like(u)], axis=-1)
        d = rays_cam.reshape(-1, 3) @ pose.rotation_matrix().T  # world directions, z_cam = 1
        o = np.asarray(pose.position, dtype=np.float64)
        n = d.shape[0]
        best_t = np.full(n, np.inf)
        best_id = np.zeros(n, dtype=np.int32)

        def consider(t: npt.NDArray[np.float64], ok: npt.NDArray[np.bool_], ident: int) -> None:
            better = ok & (t > 1e-6) & (t < best_t)
            best_t[better] = t[better]
            best_id[better] = ident

        with np.errstate(divide="ignore", invalid="ignore"):
            t_floor = -o[2] / d[:, 2]
            consider(t_floor, d[:, 2] < 0, 0)
            for axis in (0, 1):
                for plane in (self.min_xy_m[axis], self.max_xy_m[axis]):
                    t = (plane - o[axis]) / d[:, axis]
                    z = o[2] + t * d[:, 2]
                    consider(t, (d[:, axis] != 0) & (z >= 0) & (z <= self.wall_height_m), 0)
            for i, box in enumerate(self.boxes):
                lo = (np.asarray(box.min_m) - o) / d
                hi = (np.asarray(box.max_m) - o) / d
                t0 = np.nanmax(np.minimum(lo, hi), axis=1)
                t1 = np.nanmin(np.maximum(lo, hi), axis=1)
                consider(np.maximum(t0, 0.0), (t0 <= t1) & (t1 > 0), i + 1)
        hit = best_t <= max_range_m
        depth = np.where(hit, best_t, 0.0).astype(np.float32).reshape(k.height, k.width)
        instance = np.where(hit, best_id, 0).astype(np.int32).reshape(k.height, k.width)
        return depth, instance

    def detections(
        self, instance: npt.NDArray[np.int32], *, min_pixels: int = 20, score: float = 0.9
    ) -> list[Detection]:
        """A detection (tight box with exclusive ends, and the mask) for every box
        seen by at least ``min_pixels`` pixels of ``instance``."""
        out = []
        for i, box in enumerate(self.boxes):
            mask = instance == i + 1
            if int(mask.sum()) < min_pixels:
                continue
            rows = np.flatnonzero(mask.any(axis=1))
            cols = np.flatnonzero(mask.any(axis=0))
            bbox = (float(cols[0]), float(rows[0]), float(cols[-1] + 1), float(rows[-1] + 1))
            out.append(Detection(label=box.label, score=score, bbox=bbox, mask=mask))
        return out

    def collides(self, x_m: float, y_m: float, radius_m: float) -> bool:
        """Whether a disc robot of ``radius_m`` at ``(x_m, y_m)`` overlaps a wall or box."""
        if (
            x_m - radius_m < self.min_xy_m[0]
            or x_m + radius_m > self.max_xy_m[0]
            or y_m - radius_m < self.min_xy_m[1]
            or y_m + radius_m > self.max_xy_m[1]
        ):
            return True
        for box in self.boxes:
            dx = max(box.min_m[0] - x_m, x_m - box.max_m[0], 0.0)
            dy = max(box.min_m[1] - y_m, y_m - box.max_m[1], 0.0)
            if dx * dx + dy * dy < radius_m * radius_m:
                return True
        return False


@dataclass
class Robot:
    """A disc robot with a level camera ``camera_height_m`` above the floor, heading
    ``yaw_rad`` counter-clockwise from +x."""

    x_m: float = -2.0
    y_m: float = -1.5
    yaw_rad: float = 0.0
    camera_height_m: float = 0.88
    radius_m: float = 0.18
    forward_step_m: float = 0.25
    turn_deg: float = 30.0

    def pose(self) -> Pose:
        """The camera-to-world pose the server expects."""
        return Pose(
            position=(self.x_m, self.y_m, self.camera_height_m),
            orientation=xyzw_from_matrix(level_camera(self.yaw_rad)),
        )

    def apply(self, action: str, room: BoxRoom) -> bool:
        """Executes ``action``; returns ``False`` when a forward step was blocked."""
        if action == "move_forward":
            x = self.x_m + self.forward_step_m * math.cos(self.yaw_rad)
            y = self.y_m + self.forward_step_m * math.sin(self.yaw_rad)
            if room.collides(x, y, self.radius_m):
                return False
            self.x_m, self.y_m = x, y
        elif action == "turn_left":
            self.yaw_rad += math.radians(self.turn_deg)
        elif action == "turn_right":
            self.yaw_rad -= math.radians(self.turn_deg)
        return True
