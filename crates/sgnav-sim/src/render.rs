//! CPU ray caster producing the depth and instance images a real RGB-D camera plus perfect
//! segmentation would give, from a house's boxes.
//!
//! Walls (split around doors, with lintels) and objects are boxes; the floor (z = 0) and a
//! ceiling at the highest wall top are planes tested analytically, so rays leaving through a door
//! still see floor and no ray runs to infinity indoors. Each frame first culls the boxes outside
//! the view frustum and builds a hierarchy over the rest (tens of microseconds), because a
//! hierarchy over the ~20% of the house in view is shallower and its nodes overlap less than one
//! over the whole house; this roughly halves the frame time. Rays are cast through pixel centres
//! with the camera-frame direction `(x/z, y/z, 1)`, so the ray parameter *is* the z-depth along
//! the optical axis that depth cameras report, with no per-pixel normalisation.
//!
//! Two box casters answer the per-pixel query, chosen by [`RenderConfig::backend`]: the
//! hand-written [`Bvh`] (the default) and parry3d ([`crate::parry_cast`]). The per-pixel cast
//! is the simulator's hottest path and parry is about twice as slow there, so the hand-written
//! one stays in use. `sgnav bench` (release, 2-core dev machine shared with other builds;
//! composed 3x3-room house, 135 objects and 48 wall boxes, 12 poses; culling and hierarchy
//! build included) measured per frame, median / p95, and parry's median ratio:
//!
//! | frame   | hand-written BVH | parry Bvh + Cuboid     | parry Compound         | parry TriMesh          |
//! |---------|------------------|------------------------|------------------------|------------------------|
//! | 160x120 | 2.59 / 3.61 ms   | 5.40 / 9.43 ms (x2.08) | 4.96 / 6.81 ms (x1.91) | 10.4 / 15.0 ms (x4.01) |
//! | 640x480 | 44.5 / 74.3 ms   | 94.8 / 140 ms (x2.13)  | 87.2 / 122 ms (x1.96)  | 174 / 259 ms (x3.91)   |
//!
//! On those frames the Bvh + Cuboid and Compound layouts give every pixel the same instance id
//! as the hand-written caster and depths within 8e-6 m; the TriMesh layout differs at 0.3% of
//! the pixels (box edges and exact ties), so it is a benchmark entry only.

use super::bvh::{BoxPrim, Bvh, Hit, Ray};
use super::parry_cast::{ParryCaster, ParryLayout};
use super::scene::House;
use crate::camera::{Intrinsics, Pose};

pub const DEFAULT_WIDTH: u32 = 640;
pub const DEFAULT_HEIGHT: u32 = 480;
/// Field of view of the HM3D ObjectNav camera that SG-Nav was evaluated with.
pub const DEFAULT_HFOV_DEG: f32 = 79.0;
pub const CAMERA_HEIGHT_M: f32 = 0.88;
/// Depth beyond this reads 0 ("no return"), like a real sensor's range limit.
pub const DEFAULT_MAX_DEPTH_M: f32 = 10.0;

/// The default 640x480 camera.
pub fn default_intrinsics() -> Intrinsics {
    Intrinsics::from_hfov(DEFAULT_WIDTH, DEFAULT_HEIGHT, DEFAULT_HFOV_DEG.to_radians())
}

/// Which box caster answers the renderer's ray queries.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum RayBackend {
    /// The hand-written SAH hierarchy of [`crate::bvh`]: the faster one, so the default.
    #[default]
    HandWritten,
    /// parry3d, in the given layout.
    Parry(ParryLayout),
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RenderConfig {
    pub max_depth_m: f32,
    /// Close the house at the top of the walls so upward rays return a depth.
    pub ceiling: bool,
    pub backend: RayBackend,
}

impl Default for RenderConfig {
    fn default() -> Self {
        Self {
            max_depth_m: DEFAULT_MAX_DEPTH_M,
            ceiling: true,
            backend: RayBackend::HandWritten,
        }
    }
}

/// Nearest box hit from the ray's origin up to `max_t`, whichever caster answers it.
trait BoxCaster {
    fn nearest(&self, ray: &Ray, max_t: f32) -> Option<Hit>;
}

impl BoxCaster for Bvh {
    #[inline]
    fn nearest(&self, ray: &Ray, max_t: f32) -> Option<Hit> {
        self.intersect(ray, 0.0, max_t)
    }
}

impl BoxCaster for ParryCaster {
    #[inline]
    fn nearest(&self, ray: &Ray, max_t: f32) -> Option<Hit> {
        self.intersect(ray, max_t)
    }
}

/// Row-major images, index `v * width + u`.
#[derive(Debug, Clone, PartialEq)]
pub struct RenderedView {
    pub width: u32,
    pub height: u32,
    /// z-depth along the optical axis in metres; 0 = nothing within range.
    pub depth_m: Vec<f32>,
    /// 0 = floor, wall, ceiling or nothing; otherwise the object id.
    pub instance: Vec<u32>,
}

impl RenderedView {
    pub fn depth_at(&self, u: u32, v: u32) -> Option<f32> {
        self.index(u, v).map(|i| self.depth_m[i])
    }

    pub fn instance_at(&self, u: u32, v: u32) -> Option<u32> {
        self.index(u, v).map(|i| self.instance[i])
    }

    fn index(&self, u: u32, v: u32) -> Option<usize> {
        (u < self.width && v < self.height).then(|| v as usize * self.width as usize + u as usize)
    }
}

#[derive(Debug, Clone)]
pub struct Renderer {
    prims: Vec<BoxPrim>,
    /// Over all boxes, for single rays ([`Renderer::cast`]).
    bvh: Bvh,
    /// Over all boxes too, when parry answers the rays.
    parry: Option<ParryCaster>,
    ceiling_z_m: Option<f32>,
    max_depth_m: f32,
    backend: RayBackend,
}

impl Renderer {
    pub fn new(house: &House) -> Self {
        Self::with_config(house, RenderConfig::default())
    }

    pub fn with_config(house: &House, config: RenderConfig) -> Self {
        let mut prims: Vec<BoxPrim> = house
            .walls
            .iter()
            .flat_map(|w| w.solid_boxes())
            .map(|b| BoxPrim::from_box(&b, 0))
            .collect();
        prims.extend(
            house
                .objects
                .iter()
                .map(|o| BoxPrim::from_box(&o.as_box(), o.id)),
        );
        let ceiling_z_m = if config.ceiling {
            house
                .walls
                .iter()
                .map(|w| w.height_m as f32)
                .fold(None, |m: Option<f32>, h| Some(m.map_or(h, |m| m.max(h))))
        } else {
            None
        };
        let parry = match config.backend {
            RayBackend::HandWritten => None,
            RayBackend::Parry(layout) => Some(ParryCaster::build(&prims, layout)),
        };
        Self {
            bvh: Bvh::build(&prims),
            parry,
            prims,
            ceiling_z_m,
            max_depth_m: config.max_depth_m,
            backend: config.backend,
        }
    }

    pub fn backend(&self) -> RayBackend {
        self.backend
    }

    pub fn bvh(&self) -> &Bvh {
        &self.bvh
    }

    /// Nearest surface along `dir` from `origin` within `max_t` (in multiples of `dir`), with
    /// the instance id hit (0 for floor, ceiling and walls).
    pub fn cast(&self, origin: [f32; 3], dir: [f32; 3], max_t: f32) -> Option<(f32, u32)> {
        match &self.parry {
            Some(parry) => self.cast_in(parry, origin, dir, max_t),
            None => self.cast_in(&self.bvh, origin, dir, max_t),
        }
    }

    #[inline]
    fn cast_in(
        &self,
        boxes: &impl BoxCaster,
        origin: [f32; 3],
        dir: [f32; 3],
        max_t: f32,
    ) -> Option<(f32, u32)> {
        let mut limit = max_t;
        let mut plane_hit = None;
        if dir[2] < 0.0 && origin[2] > 0.0 {
            let t = -origin[2] / dir[2];
            if t <= limit {
                limit = t;
                plane_hit = Some((t, 0));
            }
        }
        if let Some(zc) = self.ceiling_z_m
            && dir[2] > 0.0
            && origin[2] < zc
        {
            let t = (zc - origin[2]) / dir[2];
            if t <= limit {
                limit = t;
                plane_hit = Some((t, 0));
            }
        }
        match boxes.nearest(&Ray::new(origin, dir), limit) {
            Some(hit) => Some((hit.t, hit.id)),
            None => plane_hit,
        }
    }

    pub fn render(&self, pose: &Pose, intrinsics: &Intrinsics) -> RenderedView {
        let visible = self.visible_prims(pose, intrinsics);
        match self.backend {
            RayBackend::HandWritten => self.render_with(&Bvh::build(&visible), pose, intrinsics),
            RayBackend::Parry(layout) => {
                self.render_with(&ParryCaster::build(&visible, layout), pose, intrinsics)
            }
        }
    }

    fn render_with(
        &self,
        frame_boxes: &impl BoxCaster,
        pose: &Pose,
        intrinsics: &Intrinsics,
    ) -> RenderedView {
        let (w, h) = (intrinsics.width, intrinsics.height);
        let n = w as usize * h as usize;
        let mut depth_m = vec![0.0f32; n];
        let mut instance = vec![0u32; n];
        let rot = pose.iso.rotation.to_rotation_matrix();
        let m = rot.matrix();
        let col = |j: usize| [m[(0, j)], m[(1, j)], m[(2, j)]];
        let (right, down, forward) = (col(0), col(1), col(2));
        let p = pose.position();
        let origin = [p.x, p.y, p.z];
        for v in 0..h {
            let yn = (v as f32 - intrinsics.cy) / intrinsics.fy;
            let row: [f32; 3] = std::array::from_fn(|k| forward[k] + down[k] * yn);
            for u in 0..w {
                let xn = (u as f32 - intrinsics.cx) / intrinsics.fx;
                let dir: [f32; 3] = std::array::from_fn(|k| row[k] + right[k] * xn);
                if let Some((t, id)) = self.cast_in(frame_boxes, origin, dir, self.max_depth_m) {
                    let i = v as usize * w as usize + u as usize;
                    depth_m[i] = t;
                    instance[i] = id;
                }
            }
        }
        RenderedView {
            width: w,
            height: h,
            depth_m,
            instance,
        }
    }

    /// Boxes that may be hit by a ray through the image within range, in input order (so exact
    /// ties resolve as with the full hierarchy). A box is culled only when all corners of its
    /// bounding box lie beyond one plane of the frustum, which is conservative.
    fn visible_prims(&self, pose: &Pose, k: &Intrinsics) -> Vec<BoxPrim> {
        // Normalised image-plane bounds at the outer pixel edges, widened against rounding.
        let margin = 1e-3;
        let x_lo = (-0.5 - k.cx) / k.fx - margin;
        let x_hi = (k.width as f32 - 0.5 - k.cx) / k.fx + margin;
        let y_lo = (-0.5 - k.cy) / k.fy - margin;
        let y_hi = (k.height as f32 - 0.5 - k.cy) / k.fy + margin;
        let to_cam = pose.iso.inverse();
        self.prims
            .iter()
            .filter(|p| {
                let (lo, hi) = p.bounds();
                let corners = (0..8).map(|i| {
                    let c = nalgebra::Point3::new(
                        if i & 1 == 0 { lo[0] } else { hi[0] },
                        if i & 2 == 0 { lo[1] } else { hi[1] },
                        if i & 4 == 0 { lo[2] } else { hi[2] },
                    );
                    to_cam * c
                });
                let mut outside = [true; 6];
                for c in corners {
                    let flags = [
                        c.z <= 0.0,
                        c.z > self.max_depth_m,
                        c.x < x_lo * c.z,
                        c.x > x_hi * c.z,
                        c.y < y_lo * c.z,
                        c.y > y_hi * c.z,
                    ];
                    for (o, f) in outside.iter_mut().zip(flags) {
                        *o &= f;
                    }
                }
                !outside.iter().any(|o| *o)
            })
            .copied()
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::{Room, SceneObject, Wall};

    /// A 10 x 6 m room; the camera at x = 1 looks along +x at the east wall whose inner face is
    /// at x = 3 when `east_x` = 3 + thickness/2.
    fn room(east_x: f64, objects: Vec<SceneObject>) -> House {
        let wall = |from_m: [f64; 2], to_m: [f64; 2]| Wall {
            from_m,
            to_m,
            height_m: 2.5,
            thickness_m: 0.1,
            doors: vec![],
        };
        House {
            id: "r".into(),
            rooms: vec![Room {
                id: "a".into(),
                room_type: "living_room".into(),
                floor_polygon_m: vec![[-5.0, -3.0], [east_x, -3.0], [east_x, 3.0], [-5.0, 3.0]],
            }],
            walls: vec![
                wall([east_x, -3.0], [east_x, 3.0]),
                wall([-5.0, -3.0], [east_x, -3.0]),
                wall([east_x, 3.0], [-5.0, 3.0]),
                wall([-5.0, 3.0], [-5.0, -3.0]),
            ],
            objects,
        }
    }

    #[test]
    fn fronto_parallel_wall_has_constant_z_depth() {
        let house = room(3.05, vec![]);
        let renderer = Renderer::new(&house);
        let k = default_intrinsics();
        let view = renderer.render(&Pose::horizontal([1.0, 0.0, CAMERA_HEIGHT_M], 0.0), &k);
        let centre = view.depth_at(320, 240).unwrap();
        assert!((centre - 2.0).abs() < 1e-3, "centre depth {centre}");
        // Off-axis but still on the wall (the wall spans y ±3 m, z 0..2.5 m at 2 m range).
        for (u, v) in [(40, 240), (600, 100), (320, 60)] {
            let d = view.depth_at(u, v).unwrap();
            assert!((d - 2.0).abs() < 1e-3, "pixel ({u},{v}) depth {d}");
            assert_eq!(view.instance_at(u, v), Some(0));
        }
        // The bottom row sees the floor, nearer than the wall.
        let floor = view.depth_at(320, 479).unwrap();
        let expected = CAMERA_HEIGHT_M / ((479.0 - k.cy) / k.fy);
        assert!(
            (floor - expected).abs() < 1e-3,
            "floor {floor} vs {expected}"
        );
    }

    #[test]
    fn box_in_front_gives_its_depth_and_id() {
        let tv = SceneObject {
            id: 7,
            category: "tv".into(),
            center_m: [2.5, 0.3, 0.9],
            half_extents_m: [0.1, 0.5, 0.3],
            yaw_rad: 0.0,
        };
        let house = room(4.05, vec![tv]);
        let renderer = Renderer::new(&house);
        let k = Intrinsics::from_hfov(160, 120, DEFAULT_HFOV_DEG.to_radians());
        let pose = Pose::horizontal([1.0, 0.0, CAMERA_HEIGHT_M], 0.0);
        let view = renderer.render(&pose, &k);
        // World (2.4, 0.3, 0.9) is the box's near face: camera x = -0.3 (left), y = -0.02 (up).
        let z = 1.4f32;
        let u = k.cx + k.fx * (-0.3 / z);
        let v = k.cy + k.fy * (-(0.9 - CAMERA_HEIGHT_M) / z);
        let (u, v) = (u.round() as u32, v.round() as u32);
        assert_eq!(view.instance_at(u, v), Some(7));
        assert!((view.depth_at(u, v).unwrap() - z).abs() < 1e-4);
        // Beside the box we see the wall 3 m away.
        assert_eq!(view.instance_at(u + 50, v), Some(0));
        assert!((view.depth_at(u + 50, v).unwrap() - 3.0).abs() < 1e-3);
        let tv_pixels = view.instance.iter().filter(|&&i| i == 7).count();
        assert!(tv_pixels > 100);
    }

    #[test]
    fn frustum_culling_changes_nothing() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(4);
        let objects = (1..=150)
            .map(|id| SceneObject {
                id,
                category: "box".into(),
                center_m: [
                    rng.gen_range(-4.5..3.5),
                    rng.gen_range(-2.5..2.5),
                    rng.gen_range(0.2..2.0),
                ],
                half_extents_m: [
                    rng.gen_range(0.05..0.6),
                    rng.gen_range(0.05..0.6),
                    rng.gen_range(0.05..0.6),
                ],
                yaw_rad: rng.gen_range(-1.0..1.0),
            })
            .collect();
        let house = room(4.05, objects);
        let renderer = Renderer::new(&house);
        let k = Intrinsics::from_hfov(96, 72, DEFAULT_HFOV_DEG.to_radians());
        for _ in 0..12 {
            let pose = Pose::horizontal(
                [
                    rng.gen_range(-4.0..3.0),
                    rng.gen_range(-2.0..2.0),
                    CAMERA_HEIGHT_M,
                ],
                rng.gen_range(-3.1..3.1),
            );
            let view = renderer.render(&pose, &k);
            let m = *pose.iso.rotation.to_rotation_matrix().matrix();
            let o = pose.position();
            for v in 0..k.height {
                for u in 0..k.width {
                    // The renderer's own arithmetic, so grazing rays agree to the bit.
                    let (xn, yn) = ((u as f32 - k.cx) / k.fx, (v as f32 - k.cy) / k.fy);
                    let d: [f32; 3] =
                        std::array::from_fn(|j| (m[(j, 2)] + m[(j, 1)] * yn) + m[(j, 0)] * xn);
                    let expected = renderer
                        .cast([o.x, o.y, o.z], d, DEFAULT_MAX_DEPTH_M)
                        .unwrap_or((0.0, 0));
                    let i = (v * k.width + u) as usize;
                    assert_eq!(view.instance[i], expected.1, "pixel ({u},{v})");
                    assert!(
                        (view.depth_m[i] - expected.0).abs() < 1e-5,
                        "pixel ({u},{v})"
                    );
                }
            }
        }
    }

    /// parry and the hand-written caster on composed houses and the small test rooms: the same
    /// instance id at every pixel and depths within 1e-4 m.
    #[test]
    fn parry_backend_renders_what_the_hand_written_one_does() {
        use crate::bench_support::{grid_house, grid_poses};
        let tv = SceneObject {
            id: 7,
            category: "tv".into(),
            center_m: [2.5, 0.3, 0.9],
            half_extents_m: [0.1, 0.5, 0.3],
            yaw_rad: 0.4,
        };
        let houses = [
            grid_house(1, 3, 3, 15),
            grid_house(2, 2, 1, 30),
            room(4.05, vec![tv]),
            room(3.05, vec![]),
        ];
        let k = Intrinsics::from_hfov(160, 120, DEFAULT_HFOV_DEG.to_radians());
        let config = |backend| RenderConfig {
            backend,
            ..RenderConfig::default()
        };
        let (mut pixels, mut object_pixels) = (0usize, 0usize);
        let mut max_diff_m = 0.0f32;
        for (h, house) in houses.iter().enumerate() {
            let hand = Renderer::with_config(house, config(RayBackend::HandWritten));
            let parry =
                Renderer::with_config(house, config(RayBackend::Parry(ParryLayout::CuboidBvh)));
            let mut poses = grid_poses(house, h as u64, 8);
            poses.push(Pose::horizontal([1.0, 0.0, CAMERA_HEIGHT_M], 0.0));
            for pose in &poses {
                let a = hand.render(pose, &k);
                let b = parry.render(pose, &k);
                assert_eq!(a.instance, b.instance, "house {h}, pose {pose:?}");
                for (da, db) in a.depth_m.iter().zip(&b.depth_m) {
                    max_diff_m = max_diff_m.max((da - db).abs());
                }
                pixels += a.instance.len();
                object_pixels += a.instance.iter().filter(|&&i| i != 0).count();
            }
            // Single rays too.
            let (o, d) = ([1.0, 0.2, CAMERA_HEIGHT_M], [1.0, 0.1, -0.05]);
            let (sa, sb) = (hand.cast(o, d, 10.0), parry.cast(o, d, 10.0));
            assert_eq!(sa.map(|s| s.1), sb.map(|s| s.1));
        }
        assert!(max_diff_m < 1e-4, "largest depth difference {max_diff_m} m");
        assert!(
            object_pixels > pixels / 10,
            "the scenes should show objects: {object_pixels} of {pixels}"
        );
    }

    #[test]
    fn out_of_range_reads_zero() {
        let house = room(3.05, vec![]);
        let renderer = Renderer::with_config(
            &house,
            RenderConfig {
                max_depth_m: 1.5,
                ceiling: false,
                backend: RayBackend::HandWritten,
            },
        );
        let view = renderer.render(
            &Pose::horizontal([1.0, 0.0, CAMERA_HEIGHT_M], 0.0),
            &Intrinsics::from_hfov(64, 48, 1.2),
        );
        assert_eq!(view.depth_at(32, 24), Some(0.0));
        assert_eq!(
            view.depth_at(32, 0),
            Some(0.0),
            "no ceiling: upward rays see nothing"
        );
    }
}
