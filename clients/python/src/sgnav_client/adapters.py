"""Pure conversions from simulator and ROS data to what ``Session.step`` takes.

No simulator or ROS package is imported: the functions read plain attributes or
mapping keys, so the real objects and hand-written dicts both work. Each returns an
:class:`AdaptedFrame` with the depth image (float32 metres), the camera-to-world
:class:`~sgnav_client.Pose` in sgnav's frame (z-up world, OpenCV optical camera) and,
where the source says, the :class:`~sgnav_client.Camera` to open the session with.

The conversions are those of the README's "Coordinate conventions" section.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from ._rotation import level_camera, matrix_from_xyzw, xyzw_from_matrix
from .types import Camera, Pose

# Habitat world (y up) to sgnav world (z up): ours = (x_h, -z_h, y_h).
HABITAT_WORLD = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])
# OpenGL camera axes (x right, y up, looking along -z) to OpenCV (x right, y down, z forward).
OPENGL_TO_OPENCV = np.diag([1.0, -1.0, -1.0])
# A ROS body-convention camera frame (x forward, y left, z up) to its optical frame:
# the columns are the optical x (right), y (down) and z (forward) axes in body axes.
ROS_BODY_TO_OPTICAL = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])


@dataclass(frozen=True)
class AdaptedFrame:
    """``depth`` (float32 metres, ``(height, width)``), ``pose`` (camera-to-world) and
    ``camera`` (``None`` when the source carries no intrinsics)."""

    depth: npt.NDArray[np.float32]
    pose: Pose
    camera: Camera | None


def _get(obj: Any, name: str) -> Any:
    """``obj.name`` or ``obj[name]``."""
    if isinstance(obj, Mapping):
        return obj[name]
    return getattr(obj, name)


def _has(obj: Any, name: str) -> bool:
    return name in obj if isinstance(obj, Mapping) else hasattr(obj, name)


def _depth_2d(depth: npt.ArrayLike) -> npt.NDArray[np.float32]:
    arr = np.asarray(depth)
    if arr.ndim == 3 and arr.shape[2] == 1:
        arr = arr[:, :, 0]
    if arr.ndim != 2:
        raise ValueError(f"depth must be (height, width), got shape {arr.shape}")
    return arr.astype(np.float32)


def _pose(rotation: npt.NDArray[np.float64], position: npt.ArrayLike) -> Pose:
    x, y, z = (float(v) for v in np.asarray(position, dtype=np.float64).reshape(3))
    return Pose(position=(x, y, z), orientation=xyzw_from_matrix(rotation))


def _quat_wxyz(rotation: Any) -> tuple[float, float, float, float]:
    """A quaternion as ``(w, x, y, z)`` from numpy-quaternion (``.w .x .y .z``),
    Magnum (``.scalar``, ``.vector``) or a plain ``[w, x, y, z]`` sequence."""
    if _has(rotation, "scalar") and _has(rotation, "vector"):
        v = _get(rotation, "vector")
        return (float(_get(rotation, "scalar")), float(v[0]), float(v[1]), float(v[2]))
    if all(_has(rotation, c) for c in "wxyz"):
        return tuple(float(_get(rotation, c)) for c in "wxyz")  # type: ignore[return-value]
    q = [float(c) for c in np.asarray(rotation, dtype=np.float64).ravel()]
    if len(q) != 4:
        raise ValueError("a Habitat rotation needs 4 components [w, x, y, z]")
    return (q[0], q[1], q[2], q[3])


def from_habitat(
    sensor_state: Any,
    depth: npt.ArrayLike,
    *,
    hfov_deg: float | None = None,
    normalized_depth: bool = False,
    max_depth_m: float | None = None,
) -> AdaptedFrame:
    """Converts Habitat's depth sensor state and observation.

    ``sensor_state`` is ``agent.get_state().sensor_states["depth"]`` (or anything with
    ``position`` ``[x, y, z]`` and ``rotation``: a numpy-quaternion, a Magnum
    quaternion or ``[w, x, y, z]``), in Habitat's y-up world with an OpenGL camera.
    The pose is ``R = R_w · R_sensor · C`` and ``p = R_w · p_sensor`` with
    ``R_w`` = :data:`HABITAT_WORLD` and ``C`` = :data:`OPENGL_TO_OPENCV`. ``depth`` is
    Habitat's z-depth in metres; with ``normalized_depth`` (the sensor's
    ``normalize_depth``) it is in [0, 1] and multiplied by ``max_depth_m`` first.
    ``hfov_deg`` (the sensor's ``hfov``) gives the camera; without it ``camera`` is
    ``None``.
    """
    w, x, y, z = _quat_wxyz(_get(sensor_state, "rotation"))
    r_sensor = matrix_from_xyzw((x, y, z, w))
    p_sensor = np.asarray(_get(sensor_state, "position"), dtype=np.float64).reshape(3)
    rotation = HABITAT_WORLD @ r_sensor @ OPENGL_TO_OPENCV
    position = HABITAT_WORLD @ p_sensor
    metres = _depth_2d(depth)
    if normalized_depth:
        if max_depth_m is None:
            raise ValueError("normalized_depth needs max_depth_m")
        metres = metres * np.float32(max_depth_m)
    height, width = metres.shape
    camera = None if hfov_deg is None else Camera(width=width, height=height, hfov_deg=float(hfov_deg))
    return AdaptedFrame(depth=metres, pose=_pose(rotation, position), camera=camera)


def _xyz(v: Any) -> tuple[float, float, float]:
    return (float(_get(v, "x")), float(_get(v, "y")), float(_get(v, "z")))


def from_ai2thor(
    event_metadata: Mapping[str, Any],
    depth_frame: npt.ArrayLike,
    *,
    camera_height_m: float | None = None,
) -> AdaptedFrame:
    """Converts an AI2-THOR ``event.metadata`` and ``event.depth_frame``.

    Unity is y-up and left-handed; the world point ``(x_u, y_u, z_u)`` becomes
    ``(x_u, z_u, y_u)``. The camera sits at the agent's ``(x_u, z_u)`` at height
    ``camera_height_m``, by default ``metadata["cameraPosition"]["y"]``. The heading
    ``yaw = π/2 − radians(agent.rotation.y)`` gives the level camera with columns
    right ``(sin yaw, −cos yaw, 0)``, down ``(0, 0, −1)``, forward ``(cos yaw, sin yaw, 0)``.
    A non-zero ``agent.cameraHorizon`` (degrees, positive looking down) then tilts it
    about its right axis: forward becomes ``cos h · forward + sin h · down``; this
    extends the README's level-camera formula. An agent rolled or pitched
    (``rotation.x``/``rotation.z`` not 0) raises ``ValueError``.

    Unity's ``fieldOfView`` (``metadata["fov"]``) is vertical, so the camera is given as
    ``fy = (h / 2) / tan(fov / 2)`` and ``fx = fy``. ``depth_frame`` is z-depth in metres.
    """
    agent = event_metadata["agent"]
    rotation = agent["rotation"]
    if abs(float(rotation.get("x", 0.0))) > 1e-3 or abs(float(rotation.get("z", 0.0))) > 1e-3:
        raise ValueError("only a yaw rotation of the agent is supported (rotation.x and .z must be 0)")
    yaw = math.pi / 2 - math.radians(float(rotation["y"]))
    horizon = math.radians(float(agent.get("cameraHorizon", 0.0)))
    tilt = np.array(
        [
            [1.0, 0.0, 0.0],
            [0.0, math.cos(horizon), math.sin(horizon)],
            [0.0, -math.sin(horizon), math.cos(horizon)],
        ]
    )
    r = level_camera(yaw) @ tilt
    x_u, _y_u, z_u = _xyz(agent["position"])
    if camera_height_m is None:
        camera_height_m = float(event_metadata["cameraPosition"]["y"])
    metres = _depth_2d(depth_frame)
    height, width = metres.shape
    fov = math.radians(float(event_metadata["fov"]))
    fy = (height / 2.0) / math.tan(fov / 2.0)
    camera = Camera(width=width, height=height, fx=fy, fy=fy)
    return AdaptedFrame(depth=metres, pose=_pose(r, (x_u, z_u, camera_height_m)), camera=camera)


def ros_image_to_array(image: Any) -> npt.NDArray[Any]:
    """The ``(height, width)`` array of a ``sensor_msgs/Image``-shaped value
    (``height``, ``width``, ``encoding``, ``step``, ``data``, optional
    ``is_bigendian``): uint16 for ``16UC1``/``mono16``, float32 for ``32FC1``."""
    encoding = str(_get(image, "encoding"))
    kinds = {"16UC1": "u2", "mono16": "u2", "32FC1": "f4"}
    if encoding not in kinds:
        raise ValueError(f"depth encoding {encoding!r} is not one of {sorted(kinds)}")
    height, width = int(_get(image, "height")), int(_get(image, "width"))
    step = int(_get(image, "step"))
    big = bool(_get(image, "is_bigendian")) if _has(image, "is_bigendian") else False
    dtype = np.dtype((">" if big else "<") + kinds[encoding])
    row_bytes = width * dtype.itemsize
    data = bytes(_get(image, "data"))
    if step < row_bytes or len(data) < step * height:
        raise ValueError(f"image data of {len(data)} bytes with step {step} cannot hold {height}x{width}")
    rows = np.frombuffer(data, dtype=np.uint8, count=step * height).reshape(height, step)
    pixels = np.ascontiguousarray(rows[:, :row_bytes]).view(dtype).reshape(height, width)
    return pixels.astype(dtype.newbyteorder("="))


def _transform_parts(transform: Any) -> tuple[tuple[float, float, float], tuple[float, float, float, float]]:
    if isinstance(transform, (tuple, list)) and len(transform) == 2:
        t, q = transform
        tx, ty, tz = (float(v) for v in t)
        qx, qy, qz, qw = (float(v) for v in q)
        return (tx, ty, tz), (qx, qy, qz, qw)
    if _has(transform, "transform"):  # geometry_msgs/TransformStamped
        transform = _get(transform, "transform")
    t = _get(transform, "translation")
    q = _get(transform, "rotation")
    return _xyz(t), (float(_get(q, "x")), float(_get(q, "y")), float(_get(q, "z")), float(_get(q, "w")))


def from_ros(
    image: Any,
    transform: Any,
    *,
    camera_info: Any = None,
    camera_frame: str = "optical",
) -> AdaptedFrame:
    """Converts a ROS depth image and the camera's tf transform.

    ``image`` is ``sensor_msgs/Image``-shaped (see :func:`ros_image_to_array`);
    ``16UC1`` is millimetres (0 = no reading), ``32FC1`` metres. ``transform`` is the
    camera's pose in the world frame, i.e. ``lookup_transform(world, camera)``: a
    ``geometry_msgs/Transform`` or ``TransformStamped`` (``translation`` x/y/z,
    ``rotation`` x/y/z/w), the same as mappings, or a ``(translation, [x, y, z, w])``
    pair. ROS worlds are z-up (REP 103), so it is used as it is when ``camera_frame``
    is ``"optical"`` (a ``*_optical_frame``: x right, y down, z forward, as OpenCV).
    With ``"body"`` (x forward, y left, z up) the fixed rotation
    :data:`ROS_BODY_TO_OPTICAL` is applied. ``camera_info`` (``sensor_msgs/CameraInfo``
    with ``k`` or ``K``, plus ``width``/``height``) gives the camera's fx, fy, cx, cy.
    """
    raw = ros_image_to_array(image)
    if raw.dtype == np.uint16:
        metres = raw.astype(np.float32) / np.float32(1000.0)
    else:
        metres = raw.astype(np.float32)
    translation, rotation = _transform_parts(transform)
    r = matrix_from_xyzw(rotation)
    if camera_frame == "body":
        r = r @ ROS_BODY_TO_OPTICAL
    elif camera_frame != "optical":
        raise ValueError("camera_frame must be 'optical' or 'body'")
    camera = None
    if camera_info is not None:
        k = _get(camera_info, "k") if _has(camera_info, "k") else _get(camera_info, "K")
        k = [float(v) for v in k]
        camera = Camera(
            width=int(_get(camera_info, "width")),
            height=int(_get(camera_info, "height")),
            fx=k[0],
            fy=k[4],
            cx=k[2],
            cy=k[5],
        )
    return AdaptedFrame(depth=metres, pose=_pose(r, translation), camera=camera)
