//! Geometry shared by perception, mapping and the simulator.
//!
//! World frame: right-handed, z up, metres. Camera frame: OpenCV optical
//! (x right, y down, z forward). A [`Pose`] is camera-to-world.

use nalgebra::{Isometry3, Point3, Quaternion, Translation3, UnitQuaternion, Vector3};

/// Pinhole intrinsics of a depth camera, in pixels.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Intrinsics {
    pub width: u32,
    pub height: u32,
    pub fx: f32,
    pub fy: f32,
    pub cx: f32,
    pub cy: f32,
}

impl Intrinsics {
    /// Square pixels with the principal point at the image centre, from a horizontal field of
    /// view in radians.
    pub fn from_hfov(width: u32, height: u32, hfov_rad: f32) -> Self {
        let fx = (width as f32 / 2.0) / (hfov_rad / 2.0).tan();
        Self {
            width,
            height,
            fx,
            fy: fx,
            cx: (width as f32 - 1.0) / 2.0,
            cy: (height as f32 - 1.0) / 2.0,
        }
    }

    /// Direction of the ray through pixel centre (u, v) in the camera frame, with z = 1.
    #[inline]
    pub fn ray(&self, u: f32, v: f32) -> Vector3<f32> {
        Vector3::new((u - self.cx) / self.fx, (v - self.cy) / self.fy, 1.0)
    }

    /// Camera-frame point of pixel (u, v) at depth `z_m` (depth is along the optical axis).
    #[inline]
    pub fn back_project(&self, u: f32, v: f32, z_m: f32) -> Point3<f32> {
        Point3::from(self.ray(u, v) * z_m)
    }

    /// Pixel (u, v) where camera-frame point `p` appears, or `None` behind the camera. The
    /// pixel may lie outside the image; callers check the bounds they need.
    #[inline]
    pub fn project(&self, p: &Point3<f32>) -> Option<[f32; 2]> {
        if p.z <= f32::EPSILON {
            return None;
        }
        Some([self.fx * p.x / p.z + self.cx, self.fy * p.y / p.z + self.cy])
    }
}

/// Camera-to-world rigid transform.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pose {
    pub iso: Isometry3<f32>,
}

impl Pose {
    /// From a position and a unit quaternion in ROS order `[qx, qy, qz, qw]`.
    pub fn from_parts(position: [f32; 3], orientation_xyzw: [f32; 4]) -> Self {
        let [qx, qy, qz, qw] = orientation_xyzw;
        let q = UnitQuaternion::from_quaternion(Quaternion::new(qw, qx, qy, qz));
        Self {
            iso: Isometry3::from_parts(Translation3::new(position[0], position[1], position[2]), q),
        }
    }

    /// A horizontal camera at `position` looking along world heading `yaw_rad`
    /// (0 = +x, counter-clockwise positive about +z).
    pub fn horizontal(position: [f32; 3], yaw_rad: f32) -> Self {
        // Optical axes expressed in world: z_c = forward, x_c = right, y_c = down.
        let forward = Vector3::new(yaw_rad.cos(), yaw_rad.sin(), 0.0);
        let right = Vector3::new(yaw_rad.sin(), -yaw_rad.cos(), 0.0);
        let down = Vector3::new(0.0, 0.0, -1.0);
        let m = nalgebra::Matrix3::from_columns(&[right, down, forward]);
        let rot = nalgebra::Rotation3::from_matrix_unchecked(m);
        let q = UnitQuaternion::from_rotation_matrix(&rot);
        Self {
            iso: Isometry3::from_parts(Translation3::new(position[0], position[1], position[2]), q),
        }
    }

    pub fn position(&self) -> Point3<f32> {
        Point3::from(self.iso.translation.vector)
    }

    /// Quaternion in ROS order `[qx, qy, qz, qw]`.
    pub fn orientation_xyzw(&self) -> [f32; 4] {
        let q = self.iso.rotation.quaternion();
        [q.i, q.j, q.k, q.w]
    }

    /// Heading of the optical axis projected on the floor plane, radians, 0 = +x.
    pub fn yaw_rad(&self) -> f32 {
        let f = self.iso.rotation * Vector3::new(0.0, 0.0, 1.0);
        f.y.atan2(f.x)
    }

    /// Camera-frame point to world frame.
    #[inline]
    pub fn to_world(&self, p: &Point3<f32>) -> Point3<f32> {
        self.iso * p
    }

    /// World-frame point to camera frame.
    #[inline]
    pub fn to_camera(&self, p: &Point3<f32>) -> Point3<f32> {
        self.iso.inverse_transform_point(p)
    }
}

/// Position and heading on the floor plane (metres, radians counter-clockwise from +x).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct PlanarPose {
    pub xy_m: [f32; 2],
    pub yaw_rad: f32,
}

/// Planar Euclidean distance.
#[inline]
pub fn distance_m(a: [f32; 2], b: [f32; 2]) -> f32 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt()
}

/// Wraps an angle to (-pi, pi].
pub fn wrap_angle_rad(a: f32) -> f32 {
    let mut x = a % std::f32::consts::TAU;
    if x > std::f32::consts::PI {
        x -= std::f32::consts::TAU;
    } else if x <= -std::f32::consts::PI {
        x += std::f32::consts::TAU;
    }
    x
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn horizontal_pose_looks_along_yaw() {
        let pose = Pose::horizontal([1.0, 2.0, 0.88], 0.5);
        assert!((pose.yaw_rad() - 0.5).abs() < 1e-5);
        // A point 2 m straight ahead of the camera lands 2 m along the heading.
        let w = pose.to_world(&Point3::new(0.0, 0.0, 2.0));
        assert!((w.x - (1.0 + 2.0 * 0.5f32.cos())).abs() < 1e-5);
        assert!((w.y - (2.0 + 2.0 * 0.5f32.sin())).abs() < 1e-5);
        assert!((w.z - 0.88).abs() < 1e-5);
        // Image "down" is world -z.
        let d = pose.to_world(&Point3::new(0.0, 1.0, 0.0));
        assert!((d.z - (0.88 - 1.0)).abs() < 1e-5);
    }

    #[test]
    fn quaternion_round_trip() {
        let pose = Pose::horizontal([0.0, 0.0, 1.0], -2.0);
        let again = Pose::from_parts([0.0, 0.0, 1.0], pose.orientation_xyzw());
        assert!((again.yaw_rad() - (-2.0)).abs() < 1e-5);
    }

    #[test]
    fn hfov_intrinsics() {
        let k = Intrinsics::from_hfov(640, 480, 79f32.to_radians());
        assert!((k.fx - 320.0 / (39.5f32.to_radians()).tan()).abs() < 1e-3);
    }

    #[test]
    fn wrap() {
        assert!((wrap_angle_rad(3.0 * std::f32::consts::PI) - std::f32::consts::PI).abs() < 1e-5);
        assert!((wrap_angle_rad(-0.1) + 0.1).abs() < 1e-6);
    }
}
