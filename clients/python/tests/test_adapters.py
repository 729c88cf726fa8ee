"""Habitat, AI2-THOR and ROS adapters against hand-computed poses, and round trips:
a pixel with depth, lifted through the adapter's pose, must land on the world point
the simulator itself would compute (mapped into sgnav's frame as the README says)."""

from __future__ import annotations

import math
import struct

import numpy as np
import pytest

from sgnav_client import Pose
from sgnav_client.adapters import from_ai2thor, from_habitat, from_ros, ros_image_to_array

S = math.sqrt(0.5)


def _same_rotation(pose: Pose, expected_xyzw: tuple[float, ...]) -> None:
    q = np.array(pose.orientation)
    e = np.array(expected_xyzw)
    assert min(np.abs(q - e).max(), np.abs(q + e).max()) < 1e-9, (q, e)


def _columns(pose: Pose) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    r = pose.rotation_matrix()
    return r[:, 0], r[:, 1], r[:, 2]  # right, down, forward


def _lift(pose: Pose, u: float, v: float, depth_m: float, fx: float, fy: float, cx: float, cy: float) -> np.ndarray:
    """sgnav's lifting: OpenCV ray with z = 1 scaled by depth, then camera-to-world."""
    p_cam = np.array([(u - cx) / fx * depth_m, (v - cy) / fy * depth_m, depth_m])
    return pose.rotation_matrix() @ p_cam + np.array(pose.position)


# --- Habitat -----------------------------------------------------------------------------


class FakeQuaternion:
    """The attributes of a numpy-quaternion value."""

    def __init__(self, w: float, x: float, y: float, z: float) -> None:
        self.w, self.x, self.y, self.z = w, x, y, z


def test_habitat_identity_sensor_looks_along_plus_y() -> None:
    state = {"position": [1.0, 1.5, 2.0], "rotation": [1.0, 0.0, 0.0, 0.0]}
    out = from_habitat(state, np.ones((3, 4), dtype=np.float32), hfov_deg=90.0)
    assert out.pose.position == (1.0, -2.0, 1.5)  # (x_h, -z_h, y_h)
    # right (1,0,0), down (0,0,-1), forward (0,1,0): a -90 degree turn about x.
    _same_rotation(out.pose, (-S, 0.0, 0.0, S))
    assert out.camera is not None and (out.camera.width, out.camera.height, out.camera.hfov_deg) == (4, 3, 90.0)


def test_habitat_yaw_90_looks_along_minus_x() -> None:
    # +90 degrees about Habitat's y: its forward -z_h turns to -x_h.
    state = {"position": [0.0, 0.0, 0.0], "rotation": FakeQuaternion(S, 0.0, S, 0.0)}
    out = from_habitat(state, np.ones((2, 2), dtype=np.float32))
    right, down, forward = _columns(out.pose)
    np.testing.assert_allclose(forward, [-1, 0, 0], atol=1e-12)
    np.testing.assert_allclose(right, [0, 1, 0], atol=1e-12)
    np.testing.assert_allclose(down, [0, 0, -1], atol=1e-12)
    assert out.camera is None


def test_habitat_normalized_depth_is_scaled() -> None:
    state = {"position": [0, 0, 0], "rotation": [1, 0, 0, 0]}
    out = from_habitat(state, np.full((2, 2, 1), 0.5, dtype=np.float32), normalized_depth=True, max_depth_m=10.0)
    np.testing.assert_array_equal(out.depth, np.full((2, 2), 5.0, dtype=np.float32))
    with pytest.raises(ValueError):
        from_habitat(state, np.zeros((2, 2)), normalized_depth=True)


@pytest.mark.parametrize("seed", range(5))
def test_habitat_round_trip_lands_on_habitats_own_world_point(seed: int) -> None:
    rng = np.random.default_rng(seed)
    q = rng.normal(size=4)
    w, x, y, z = q / np.linalg.norm(q)
    p_sensor = rng.uniform(-5, 5, size=3)
    out = from_habitat({"position": p_sensor, "rotation": [w, x, y, z]}, np.ones((4, 6), dtype=np.float32))
    u, v, d, f, cx, cy = 4.0, 1.0, 2.7, 3.0, 2.5, 1.5
    # Habitat: OpenGL camera point (y up, looking along -z), then its world.
    p_gl = np.array([(u - cx) / f * d, -(v - cy) / f * d, -d])
    r_sensor = np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )
    xh, yh, zh = r_sensor @ p_gl + p_sensor
    np.testing.assert_allclose(_lift(out.pose, u, v, d, f, f, cx, cy), [xh, -zh, yh], atol=1e-9)


# --- AI2-THOR ----------------------------------------------------------------------------


def _thor(rotation_y: float, horizon: float = 0.0) -> dict[str, object]:
    return {
        "agent": {
            "position": {"x": 1.0, "y": 0.9, "z": 2.0},
            "rotation": {"x": 0.0, "y": rotation_y, "z": 0.0},
            "cameraHorizon": horizon,
        },
        "cameraPosition": {"x": 1.0, "y": 1.5, "z": 2.0},
        "fov": 90.0,
    }


def test_ai2thor_heading_zero_looks_along_plus_y_with_vertical_fov_intrinsics() -> None:
    out = from_ai2thor(_thor(0.0), np.ones((300, 400), dtype=np.float32))
    assert out.pose.position == (1.0, 2.0, 1.5)  # (x_u, z_u, camera y_u)
    right, down, forward = _columns(out.pose)
    np.testing.assert_allclose(forward, [0, 1, 0], atol=1e-12)
    np.testing.assert_allclose(right, [1, 0, 0], atol=1e-12)
    np.testing.assert_allclose(down, [0, 0, -1], atol=1e-12)
    # fov 90 is vertical: fy = (300 / 2) / tan(45) = 150, and fx = fy (not 200).
    assert out.camera is not None
    assert (out.camera.width, out.camera.height) == (400, 300)
    assert out.camera.fx == pytest.approx(150.0) and out.camera.fy == pytest.approx(150.0)
    assert out.camera.hfov_deg is None


def test_ai2thor_heading_90_looks_along_plus_x() -> None:
    out = from_ai2thor(_thor(90.0), np.ones((2, 2), dtype=np.float32), camera_height_m=0.88)
    assert out.pose.position == (1.0, 2.0, 0.88)
    # Level camera looking along +x: the README's example orientation.
    _same_rotation(out.pose, (-0.5, 0.5, -0.5, 0.5))


@pytest.mark.parametrize(("rotation_y", "horizon"), [(0.0, 0.0), (37.0, 0.0), (210.0, 30.0), (300.0, -20.0)])
def test_ai2thor_round_trip_lands_on_unitys_own_world_point(rotation_y: float, horizon: float) -> None:
    out = from_ai2thor(_thor(rotation_y, horizon), np.ones((300, 400), dtype=np.float32))
    assert out.camera is not None and out.camera.fx is not None and out.camera.fy is not None
    u, v, d = 310.0, 40.0, 3.2
    cx, cy = (400 - 1) / 2, (300 - 1) / 2
    x_c, y_down, z_c = (u - cx) / out.camera.fx * d, (v - cy) / out.camera.fy * d, d
    # Unity (left-handed, y up): yaw clockwise from above, then pitch down by horizon.
    t, h = math.radians(rotation_y), math.radians(horizon)
    fwd, right, up = np.array([math.sin(t), 0, math.cos(t)]), np.array([math.cos(t), 0, -math.sin(t)]), np.array([0.0, 1, 0])
    fwd_h = math.cos(h) * fwd - math.sin(h) * up
    up_h = math.cos(h) * up + math.sin(h) * fwd
    p_u = np.array([1.0, 1.5, 2.0]) + x_c * right + (-y_down) * up_h + z_c * fwd_h
    np.testing.assert_allclose(_lift(out.pose, u, v, d, out.camera.fx, out.camera.fy, cx, cy), [p_u[0], p_u[2], p_u[1]], atol=1e-9)


def test_ai2thor_refuses_a_rolled_agent() -> None:
    meta = _thor(0.0)
    meta["agent"]["rotation"]["z"] = 5.0  # type: ignore[index]
    with pytest.raises(ValueError):
        from_ai2thor(meta, np.ones((2, 2), dtype=np.float32))


# --- ROS ---------------------------------------------------------------------------------


def test_ros_16uc1_with_row_padding_and_big_endian() -> None:
    values = [[1000, 0, 2500], [65535, 7, 1]]
    data = b"".join(struct.pack(">3H", *row) + b"\xee\xee" for row in values)  # step = 8
    image = {"height": 2, "width": 3, "encoding": "16UC1", "is_bigendian": 1, "step": 8, "data": data}
    np.testing.assert_array_equal(ros_image_to_array(image), np.array(values, dtype=np.uint16))
    out = from_ros(image, ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0)))
    np.testing.assert_allclose(out.depth, np.array(values) / 1000.0, rtol=1e-6)


class Obj:
    def __init__(self, **kw: object) -> None:
        self.__dict__.update(kw)


def test_ros_32fc1_and_optical_transform_are_used_as_given() -> None:
    data = struct.pack("<4f", 1.0, float("nan"), 2.0, 3.5)
    image = Obj(height=2, width=2, encoding="32FC1", is_bigendian=0, step=8, data=data)
    stamped = Obj(
        transform=Obj(translation=Obj(x=1.0, y=2.0, z=0.5), rotation=Obj(x=-0.5, y=0.5, z=-0.5, w=0.5))
    )
    info = Obj(width=2, height=2, k=[500.0, 0, 0.5, 0, 510.0, 0.25, 0, 0, 1])
    out = from_ros(image, stamped, camera_info=info)
    assert out.depth.dtype == np.float32 and math.isnan(out.depth[0, 1]) and out.depth[1, 1] == 3.5
    assert out.pose.position == (1.0, 2.0, 0.5)
    _same_rotation(out.pose, (-0.5, 0.5, -0.5, 0.5))
    assert out.camera is not None
    assert (out.camera.fx, out.camera.fy, out.camera.cx, out.camera.cy) == (500.0, 510.0, 0.5, 0.25)


def test_ros_body_frame_camera_gets_the_optical_rotation() -> None:
    image = {"height": 1, "width": 1, "encoding": "32FC1", "step": 4, "data": struct.pack("<f", 1.0)}
    # Body frame aligned with the world (x forward): the optical camera looks along +x,
    # right is -y and down is -z: again the README's example orientation.
    tf = {"translation": {"x": 0, "y": 0, "z": 1}, "rotation": {"x": 0, "y": 0, "z": 0, "w": 1}}
    out = from_ros(image, tf, camera_frame="body")
    _same_rotation(out.pose, (-0.5, 0.5, -0.5, 0.5))
    # Yawed 90 degrees left (about z): the camera now looks along +y.
    tf["rotation"] = {"x": 0, "y": 0, "z": S, "w": S}
    right, down, forward = _columns(from_ros(image, tf, camera_frame="body").pose)
    np.testing.assert_allclose(forward, [0, 1, 0], atol=1e-12)
    np.testing.assert_allclose(right, [1, 0, 0], atol=1e-12)


def test_ros_refuses_other_encodings() -> None:
    with pytest.raises(ValueError):
        ros_image_to_array({"height": 1, "width": 1, "encoding": "rgb8", "step": 3, "data": b"abc"})
