//! The renderer's nearest-box ray query built on parry3d, as an alternative to the hand-written
//! hierarchy in [`crate::bvh`].
//!
//! Three ways of putting the house into parry are offered, because which is fastest was
//! measured rather than assumed (`sgnav bench`, section "geometry: hand-written vs parry3d"):
//!
//! * [`ParryLayout::CuboidBvh`]: a `parry3d::partitioning::Bvh` over the boxes' world AABBs,
//!   walked depth-first with [`Bvh::traverse`], and each leaf tested as a `Cuboid` placed by its
//!   isometry (`RayCast::cast_ray`). The walk keeps the best hit so far and breaks exact ties by
//!   input index, so it answers exactly what the hand-written hierarchy answers up to the
//!   rounding of the rotated boxes (axis-aligned boxes, walls included, give the same bits).
//! * [`ParryLayout::Compound`]: one `Compound` shape of cuboids and its own best-first ray cast
//!   (`CompositeShapeRef::cast_local_ray`). Exact ties go to whichever box parry reaches first.
//! * [`ParryLayout::TriMesh`]: twelve triangles per box in one `TriMesh`; the triangle index
//!   over twelve is the box. Triangle tests round differently from slab tests, and ties are
//!   parry's, so this one is only a benchmark entry.
//!
//! The renderer still uses the hand-written hierarchy by default: on the composed bench house
//! every parry layout renders a frame more slowly, Compound x1.9 and Bvh + Cuboid x2.1 at
//! both 160x120 and 640x480 (numbers in [`crate::render`]'s module doc).
//! Rays here start at their origin (`t` from 0), which is all the renderer asks for.

use parry3d::bounding_volume::Aabb;
use parry3d::math::{Isometry, Point, Vector};
use parry3d::partitioning::{Bvh, BvhBuildStrategy, TraversalAction};
use parry3d::query::{Ray as ParryRay, RayCast};
use parry3d::shape::{CompositeShapeRef, Compound, Cuboid, SharedShape, TriMesh};

use super::bvh::{BoxPrim, Hit, Ray};

/// How the boxes are handed to parry3d.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum ParryLayout {
    /// parry's `Bvh` over the boxes' AABBs plus a `Cuboid` ray cast per leaf.
    #[default]
    CuboidBvh,
    /// One `Compound` of cuboids, cast with parry's own composite-shape ray cast.
    Compound,
    /// One `TriMesh` of twelve triangles per box.
    TriMesh,
}

impl ParryLayout {
    pub const ALL: [ParryLayout; 3] = [Self::CuboidBvh, Self::Compound, Self::TriMesh];

    pub fn name(self) -> &'static str {
        match self {
            Self::CuboidBvh => "parry Bvh + Cuboid",
            Self::Compound => "parry Compound",
            Self::TriMesh => "parry TriMesh",
        }
    }
}

#[derive(Clone)]
enum Scene {
    /// No boxes: every ray misses (parry refuses empty compounds and meshes).
    Empty,
    CuboidBvh {
        bvh: Bvh,
        boxes: Vec<(Isometry<f32>, Cuboid)>,
    },
    Compound(Compound),
    TriMesh(TriMesh),
}

/// Nearest-box ray queries over a fixed set of boxes, answered by parry3d.
#[derive(Clone)]
pub struct ParryCaster {
    layout: ParryLayout,
    scene: Scene,
    /// Instance id of each input box.
    ids: Vec<u32>,
}

impl std::fmt::Debug for ParryCaster {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ParryCaster")
            .field("layout", &self.layout)
            .field("boxes", &self.ids.len())
            .finish()
    }
}

/// The box's pose: its centre and its yaw about +z (0 for the boxes [`BoxPrim::from_box`]
/// turned axis-aligned, so that those are tested without any rotation).
fn isometry(p: &BoxPrim) -> Isometry<f32> {
    let yaw_rad = if p.sin_yaw == 0.0 && p.cos_yaw == 1.0 {
        0.0
    } else {
        p.sin_yaw.atan2(p.cos_yaw)
    };
    Isometry::new(Vector::from(p.center), Vector::new(0.0, 0.0, yaw_rad))
}

fn world_aabb(p: &BoxPrim) -> Aabb {
    let (lo, hi) = p.bounds();
    Aabb::new(Point::from(lo), Point::from(hi))
}

/// Corners of a box of half extents `h` in the order `x + 2y + 4z` (bit set = `+h`), and the
/// twelve outward triangles of its six faces.
fn box_triangles(iso: &Isometry<f32>, h: [f32; 3]) -> ([Point<f32>; 8], [[u32; 3]; 12]) {
    let corners = std::array::from_fn(|i| {
        let s = |bit: usize, k: usize| if i & bit == 0 { -h[k] } else { h[k] };
        iso * Point::new(s(1, 0), s(2, 1), s(4, 2))
    });
    let faces = [
        [0, 2, 6, 4],
        [1, 5, 7, 3],
        [0, 4, 5, 1],
        [2, 3, 7, 6],
        [0, 1, 3, 2],
        [4, 6, 7, 5],
    ];
    let mut tris = [[0u32; 3]; 12];
    for (f, q) in faces.iter().enumerate() {
        tris[2 * f] = [q[0], q[1], q[2]];
        tris[2 * f + 1] = [q[0], q[2], q[3]];
    }
    (corners, tris)
}

impl ParryCaster {
    /// Puts `prims` into parry in the given layout; hits report each box's input index.
    pub fn build(prims: &[BoxPrim], layout: ParryLayout) -> Self {
        let ids = prims.iter().map(|p| p.id).collect();
        let scene = if prims.is_empty() {
            Scene::Empty
        } else {
            match layout {
                ParryLayout::CuboidBvh => Scene::CuboidBvh {
                    bvh: Bvh::from_iter(
                        BvhBuildStrategy::Binned,
                        prims.iter().map(world_aabb).enumerate(),
                    ),
                    boxes: prims
                        .iter()
                        .map(|p| (isometry(p), Cuboid::new(Vector::from(p.half))))
                        .collect(),
                },
                ParryLayout::Compound => Scene::Compound(Compound::new(
                    prims
                        .iter()
                        .map(|p| {
                            (
                                isometry(p),
                                SharedShape::cuboid(p.half[0], p.half[1], p.half[2]),
                            )
                        })
                        .collect(),
                )),
                ParryLayout::TriMesh => {
                    let mut vertices = Vec::with_capacity(8 * prims.len());
                    let mut indices = Vec::with_capacity(12 * prims.len());
                    for p in prims {
                        let base = vertices.len() as u32;
                        let (corners, tris) = box_triangles(&isometry(p), p.half);
                        vertices.extend(corners);
                        indices.extend(tris.map(|t| t.map(|v| v + base)));
                    }
                    // Only an empty index list is refused, and that case is `Empty` above.
                    match TriMesh::new(vertices, indices) {
                        Ok(mesh) => Scene::TriMesh(mesh),
                        Err(_) => Scene::Empty,
                    }
                }
            }
        };
        Self { layout, scene, ids }
    }

    pub fn layout(&self) -> ParryLayout {
        self.layout
    }

    pub fn len(&self) -> usize {
        self.ids.len()
    }

    pub fn is_empty(&self) -> bool {
        self.ids.is_empty()
    }

    /// Nearest box crossing with `0 <= t <= max_t` (in multiples of `ray.dir`). A ray starting
    /// inside a box reports where it leaves it, as the hand-written test does.
    pub fn intersect(&self, ray: &Ray, max_t: f32) -> Option<Hit> {
        let pray = ParryRay::new(Point::from(ray.origin), Vector::from(ray.dir));
        let hit = |prim: u32, t: f32| {
            let id = *self.ids.get(prim as usize)?;
            Some(Hit { t, id, prim })
        };
        match &self.scene {
            Scene::Empty => None,
            Scene::CuboidBvh { bvh, boxes } => {
                let mut best: Option<Hit> = None;
                let mut limit = max_t;
                bvh.traverse(|node| {
                    // Solid, so a node the ray starts in is entered at 0; equality with the
                    // best hit is kept, so that an exact tie can still go to a lower index.
                    if node.aabb().cast_local_ray(&pray, limit, true).is_none() {
                        return TraversalAction::Prune;
                    }
                    if let Some(prim) = node.leaf_data()
                        && let Some((iso, cuboid)) = boxes.get(prim as usize)
                        // Unbounded: parry clamps an exit beyond its limit to the limit itself.
                        && let Some(t) = cuboid.cast_ray(iso, &pray, f32::MAX, false)
                        && t <= limit
                        && best.is_none_or(|b| t < b.t || (t == b.t && prim < b.prim))
                        && let Some(h) = hit(prim, t)
                    {
                        best = Some(h);
                        limit = t;
                    }
                    TraversalAction::Continue
                });
                best
            }
            Scene::Compound(c) => {
                // parry keeps only hits strictly below its limit; one ulp more keeps `t = max_t`.
                let (prim, t) =
                    CompositeShapeRef(c).cast_local_ray(&pray, max_t.next_up(), false)?;
                if t <= max_t { hit(prim, t) } else { None }
            }
            Scene::TriMesh(m) => {
                let (tri, t) =
                    CompositeShapeRef(m).cast_local_ray(&pray, max_t.next_up(), false)?;
                if t <= max_t { hit(tri / 12, t) } else { None }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bvh::{Bvh as HandBvh, intersect_brute_force};
    use crate::scene::OrientedBox;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn random_boxes(rng: &mut ChaCha8Rng, n: usize) -> Vec<BoxPrim> {
        (0..n)
            .map(|i| {
                let yaw: f64 = match i % 3 {
                    0 => 0.0,
                    1 => std::f64::consts::FRAC_PI_2,
                    _ => rng.gen_range(-3.0..3.0),
                };
                BoxPrim::from_box(
                    &OrientedBox {
                        center_m: [
                            rng.gen_range(0.0..15.0),
                            rng.gen_range(0.0..12.0),
                            rng.gen_range(0.0..2.0),
                        ],
                        half_extents_m: [
                            rng.gen_range(0.05..1.5),
                            rng.gen_range(0.05..1.0),
                            rng.gen_range(0.05..1.0),
                        ],
                        yaw_rad: yaw,
                    },
                    i as u32 + 1,
                )
            })
            .collect()
    }

    /// Every layout against brute force on random rays, rays starting inside boxes included.
    #[test]
    fn layouts_agree_with_the_hand_written_caster() {
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let prims = random_boxes(&mut rng, 200);
        let hand = HandBvh::build(&prims);
        let casters = ParryLayout::ALL.map(|l| ParryCaster::build(&prims, l));
        let mut hits = 0;
        let mut same_box = [0usize; 3];
        let rays = 5_000;
        for _ in 0..rays {
            let origin = [
                rng.gen_range(-1.0..16.0),
                rng.gen_range(-1.0..13.0),
                rng.gen_range(0.0..2.5),
            ];
            let dir = [
                rng.gen_range(-1.0..1.0),
                rng.gen_range(-1.0..1.0),
                rng.gen_range(-0.5..0.5),
            ];
            let ray = Ray::new(origin, dir);
            let expected = intersect_brute_force(&prims, &ray, 0.0, 20.0);
            assert_eq!(hand.intersect(&ray, 0.0, 20.0), expected);
            for (k, c) in casters.iter().enumerate() {
                let got = c.intersect(&ray, 20.0);
                match (got, expected) {
                    (None, None) => same_box[k] += 1,
                    (Some(g), Some(e)) => {
                        assert!((g.t - e.t).abs() < 1e-4, "{:?}: {g:?} vs {e:?}", c.layout());
                        same_box[k] += usize::from(g.prim == e.prim);
                        let p = &prims[e.prim as usize];
                        if k == 0 && p.sin_yaw == 0.0 && p.cos_yaw == 1.0 {
                            assert_eq!(g.t.to_bits(), e.t.to_bits(), "axis-aligned: same bits");
                        }
                    }
                    (g, e) => panic!("{:?}: {g:?} vs {e:?} for {ray:?}", c.layout()),
                }
            }
            hits += usize::from(expected.is_some());
        }
        assert!(hits > 1500, "the test should exercise hits, got {hits}");
        assert_eq!(
            same_box[0], rays,
            "the Bvh + Cuboid layout picks the same box"
        );
        for (k, n) in same_box.iter().enumerate() {
            assert!(*n >= rays - 2, "{:?}: {n} of {rays}", ParryLayout::ALL[k]);
        }
    }

    #[test]
    fn limits_and_empty_sets() {
        let b = BoxPrim::from_box(
            &OrientedBox {
                center_m: [3.0, 0.0, 0.0],
                half_extents_m: [0.5; 3],
                yaw_rad: 0.0,
            },
            4,
        );
        let ray = Ray::new([0.0; 3], [1.0, 0.0, 0.0]);
        let inside = Ray::new([3.0, 0.0, 0.0], [1.0, 0.0, 0.0]);
        for layout in ParryLayout::ALL {
            assert!(
                ParryCaster::build(&[], layout)
                    .intersect(&ray, 10.0)
                    .is_none()
            );
            let c = ParryCaster::build(&[b], layout);
            let hit = c.intersect(&ray, 10.0).unwrap();
            assert_eq!((hit.t, hit.id, hit.prim), (2.5, 4, 0), "{layout:?}");
            assert!(
                c.intersect(&ray, 2.5).is_some(),
                "{layout:?}: max_t is inclusive"
            );
            assert!(c.intersect(&ray, 2.4).is_none(), "{layout:?}");
            let exit = c.intersect(&inside, 10.0).unwrap();
            assert!((exit.t - 0.5).abs() < 1e-6, "{layout:?}: {exit:?}");
            assert!(
                c.intersect(&inside, 0.4).is_none(),
                "{layout:?}: an exit beyond the limit is no hit"
            );
        }
    }
}
