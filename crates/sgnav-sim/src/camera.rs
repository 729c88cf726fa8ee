//! The simulator's camera: pinhole intrinsics and the level camera pose of the simulated
//! robot, in the contract's conventions (world z up; camera frame OpenCV optical, x right,
//! y down, z forward; a pose is camera-to-world). The simulator keeps its own copy so that
//! it depends on nothing of the service but the wire contract.

use nalgebra::{Isometry3, Matrix3, Point3, Rotation3, Translation3, UnitQuaternion, Vector3};

/// Pinhole intrinsics in pixels.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Intrinsics {
    pub width: u32,
    pub height: u32,
    pub fx: f32,
    pub fy: f32,
    pub cx: f32,
    pub cy: f32,
}

impl Intrinsics {
    /// Square pixels, principal point at the image centre, from a horizontal field of view.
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
}

/// Camera-to-world rigid transform.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pose {
    pub iso: Isometry3<f32>,
}

impl Pose {
    /// A level camera at `position` looking along world heading `yaw_rad` (0 = +x,
    /// counter-clockwise about +z): its optical axes in world are right = (sin, −cos, 0),
    /// down = (0, 0, −1), forward = (cos, sin, 0).
    pub fn horizontal(position: [f32; 3], yaw_rad: f32) -> Self {
        let (s, c) = yaw_rad.sin_cos();
        let columns = [
            Vector3::new(s, -c, 0.0),
            Vector3::new(0.0, 0.0, -1.0),
            Vector3::new(c, s, 0.0),
        ];
        let rotation = Rotation3::from_matrix_unchecked(Matrix3::from_columns(&columns));
        Self {
            iso: Isometry3::from_parts(
                Translation3::new(position[0], position[1], position[2]),
                UnitQuaternion::from_rotation_matrix(&rotation),
            ),
        }
    }

    pub fn position(&self) -> Point3<f32> {
        Point3::from(self.iso.translation.vector)
    }

    /// Quaternion in ROS order `[qx, qy, qz, qw]`, as the contract sends it.
    pub fn orientation_xyzw(&self) -> [f32; 4] {
        let q = self.iso.rotation.quaternion();
        [q.i, q.j, q.k, q.w]
    }
}

/// Wraps an angle to (−π, π].
pub fn wrap_angle_rad(a: f32) -> f32 {
    let x = a % std::f32::consts::TAU;
    if x > std::f32::consts::PI {
        x - std::f32::consts::TAU
    } else if x <= -std::f32::consts::PI {
        x + std::f32::consts::TAU
    } else {
        x
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn level_camera_looks_along_its_heading() {
        let pose = Pose::horizontal([1.0, 2.0, 0.88], 0.5);
        let ahead = pose.iso * Point3::new(0.0, 0.0, 2.0);
        assert!((ahead.x - (1.0 + 2.0 * 0.5f32.cos())).abs() < 1e-5);
        assert!((ahead.y - (2.0 + 2.0 * 0.5f32.sin())).abs() < 1e-5);
        assert!((ahead.z - 0.88).abs() < 1e-5);
        // The camera's y axis (down in the image) points to the floor.
        let below = pose.iso * Point3::new(0.0, 1.0, 0.0);
        assert!((below.z - (0.88 - 1.0)).abs() < 1e-5);
        let q = pose.orientation_xyzw();
        assert!((q.iter().map(|v| v * v).sum::<f32>() - 1.0).abs() < 1e-5);
        assert!((wrap_angle_rad(3.5) - (3.5 - std::f32::consts::TAU)).abs() < 1e-6);
        assert_eq!(wrap_angle_rad(1.0), 1.0);
    }
}
