//! Deterministic synthetic scenes shared by the graph's tests and the project's benchmark, so
//! `sgnav bench` times `OnlineGraph::update` on scenes the tests check for correctness. It
//! sits above the graph and the reasoner (the bench graph's questions are answered by the
//! embedded reasoner), and nothing in the core depends on it.
//!
//! Depth is rendered exactly, the same way as [`crate::mapping::bench_support::room_depth`]:
//! each pixel ray is intersected with the floor plane and with every box (slab method), and
//! the nearest hit wins.

use nalgebra::Point3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::geom::{Intrinsics, Pose};
use crate::graph::{GraphConfig, GraphError, OnlineGraph, UpdateReport};
use crate::mapping::bench_support::{CAMERA_HEIGHT_M, ROOM_HFOV_RAD};
use crate::mapping::{Cell, GridSpec, OccupancyGrid};
use crate::perception::{DepthImage, Detection, Frame, Mask};
use crate::reasoning::{EmbeddedReasoner, answer_graph_questions};

/// An object's box in the synthetic world, metres.
#[derive(Debug, Clone, PartialEq)]
pub struct SceneBox {
    pub label: String,
    pub min: [f32; 3],
    pub max: [f32; 3],
}

impl SceneBox {
    pub fn new(label: &str, min: [f32; 3], max: [f32; 3]) -> Self {
        Self {
            label: label.to_string(),
            min,
            max,
        }
    }

    /// Points on the box's faces except the bottom, `spacing_m` apart: what a robot could see
    /// of it from all around.
    pub fn surface_points(&self, spacing_m: f32) -> Vec<Point3<f32>> {
        let n = |a: usize| {
            let (lo, hi) = (
                self.min.get(a).copied().unwrap_or(0.0),
                self.max.get(a).copied().unwrap_or(0.0),
            );
            (((hi - lo) / spacing_m).round() as usize).clamp(1, 1000)
        };
        let (nx, ny, nz) = (n(0), n(1), n(2));
        let at = |a: usize, i: usize, count: usize| {
            let (lo, hi) = (
                self.min.get(a).copied().unwrap_or(0.0),
                self.max.get(a).copied().unwrap_or(0.0),
            );
            lo + (hi - lo) * i as f32 / count as f32
        };
        let mut out = Vec::new();
        for i in 0..=nx {
            for j in 0..=ny {
                for k in 1..=nz {
                    let face = i == 0 || i == nx || j == 0 || j == ny || k == nz;
                    if face {
                        out.push(Point3::new(at(0, i, nx), at(1, j, ny), at(2, k, nz)));
                    }
                }
            }
        }
        out
    }
}

/// Exact depth of `boxes` on a floor at z = 0, and per pixel the index of the box it sees.
/// Rays that hit nothing (above the horizon, no box) read 0.0, as a sensor without a
/// return does.
pub fn render_boxes(
    k: &Intrinsics,
    pose: &Pose,
    boxes: &[SceneBox],
) -> (Vec<f32>, Vec<Option<usize>>) {
    let o = pose.iso.translation.vector;
    let origin = [o.x, o.y, o.z];
    // Boxes entirely behind the camera cannot be hit; skipping them keeps large scenes cheap.
    let forward = pose.iso.rotation * nalgebra::Vector3::new(0.0, 0.0, 1.0);
    let candidates: Vec<(usize, &SceneBox)> = boxes
        .iter()
        .enumerate()
        .filter(|(_, b)| {
            (0..8).any(|c| {
                let corner = [
                    if c & 1 == 0 { b.min[0] } else { b.max[0] },
                    if c & 2 == 0 { b.min[1] } else { b.max[1] },
                    if c & 4 == 0 { b.min[2] } else { b.max[2] },
                ];
                let rel = [
                    corner[0] - origin[0],
                    corner[1] - origin[1],
                    corner[2] - origin[2],
                ];
                rel[0] * forward.x + rel[1] * forward.y + rel[2] * forward.z > 0.0
            })
        })
        .collect();
    let n = k.width as usize * k.height as usize;
    let mut depth = Vec::with_capacity(n);
    let mut hits = Vec::with_capacity(n);
    for v in 0..k.height {
        for u in 0..k.width {
            // Camera-frame ray with z = 1, so the hit parameter is the depth itself.
            let d = pose.iso.rotation * k.ray(u as f32, v as f32);
            let dir = [d.x, d.y, d.z];
            let mut best = if d.z < 0.0 { -o.z / d.z } else { f32::INFINITY };
            let mut hit = None;
            for &(i, b) in &candidates {
                if let Some(t) = ray_box(origin, dir, b)
                    && t < best
                {
                    best = t;
                    hit = Some(i);
                }
            }
            depth.push(if best.is_finite() { best } else { 0.0 });
            hits.push(hit);
        }
    }
    (depth, hits)
}

/// Entry parameter of the ray into the box (slab method), `None` if it misses or the box is
/// behind.
fn ray_box(o: [f32; 3], d: [f32; 3], b: &SceneBox) -> Option<f32> {
    let (mut t0, mut t1) = (0.0f32, f32::INFINITY);
    for ((&oa, &da), (&lo, &hi)) in o.iter().zip(&d).zip(b.min.iter().zip(&b.max)) {
        if da.abs() < 1e-12 {
            if oa < lo || oa > hi {
                return None;
            }
            continue;
        }
        let (a, c) = ((lo - oa) / da, (hi - oa) / da);
        let (near, far) = if a < c { (a, c) } else { (c, a) };
        t0 = t0.max(near);
        t1 = t1.min(far);
        if t0 > t1 {
            return None;
        }
    }
    (t0 > 0.0).then_some(t0)
}

/// One masked detection per box seen by at least `min_pixels` pixels, in box order.
pub fn detections_from_hits(
    k: &Intrinsics,
    boxes: &[SceneBox],
    hits: &[Option<usize>],
    min_pixels: usize,
    score: f32,
) -> Vec<Detection> {
    let mut out = Vec::new();
    for (i, b) in boxes.iter().enumerate() {
        let bits: Vec<bool> = hits.iter().map(|h| *h == Some(i)).collect();
        if bits.iter().filter(|x| **x).count() < min_pixels {
            continue;
        }
        let Some(mask) = Mask::from_rowmajor(&bits, k.width, k.height) else {
            continue;
        };
        let Some([x0, y0, x1, y1]) = mask.bounds() else {
            continue;
        };
        out.push(Detection {
            label: b.label.clone(),
            score,
            bbox: [x0 as f32, y0 as f32, x1 as f32, y1 as f32],
            mask: Some(mask),
        });
    }
    out
}

/// A frame as `perception::decode_frame` would produce it.
pub fn frame(
    seq: u64,
    k: &Intrinsics,
    pose: Pose,
    depth_m: Vec<f32>,
    detections: Vec<Detection>,
) -> Frame {
    Frame {
        seq,
        timestamp_s: seq as f64 * 0.1,
        pose,
        depth: DepthImage {
            width: k.width,
            height: k.height,
            depth_m,
        },
        rgb: None,
        detections,
    }
}

/// Room grid of the benchmark apartment: `ROOMS_X` x `ROOMS_Y` rooms of `ROOM_SIDE_M`, walls
/// 10 cm thick, a 0.9 m door in the middle of every shared wall. More objects than its
/// rooms hold get a larger, near-square apartment ([`room_layout`]).
pub const ROOMS_X: usize = 6;
pub const ROOMS_Y: usize = 3;
pub const ROOM_SIDE_M: f32 = 4.0;
const WALL_HALF_M: f32 = 0.05;
const DOOR_HALF_M: f32 = 0.45;

/// Furniture slots per room: x offsets from the room's west wall, y offsets from its south
/// wall. A camera at the middle of the west wall looking east sees ten of the twelve.
const SLOT_X_M: [f32; 3] = [1.2, 2.2, 3.2];
const SLOT_Y_M: [f32; 4] = [0.5, 1.5, 2.5, 3.5];

const CATEGORIES: [&str; 24] = [
    "chair",
    "table",
    "sofa",
    "bed",
    "nightstand",
    "cabinet",
    "plant",
    "tv",
    "toilet",
    "sink",
    "desk",
    "lamp",
    "armchair",
    "dresser",
    "shelf",
    "refrigerator",
    "stove",
    "bathtub",
    "trash can",
    "coffee table",
    "dining table",
    "microwave",
    "bookshelf",
    "counter",
];

/// The apartment's occupancy grid (walls and the boxes' footprints are obstacles) and
/// `objects` boxes in room-major order, twelve slots a room, with seeded random sizes.
pub fn apartment(objects: usize, seed: u64) -> Result<(OccupancyGrid, Vec<SceneBox>), GraphError> {
    let map_err =
        |e: crate::mapping::MappingError| GraphError::InvalidConfig(format!("bench grid: {e}"));
    let (rooms_x, rooms_y) = room_layout(objects);
    let width_m = rooms_x as f32 * ROOM_SIDE_M;
    let height_m = rooms_y as f32 * ROOM_SIDE_M;
    let default = GridSpec::default();
    // A margin of a metre around the walls; the default 40 m grid unless that is too small.
    let spec = GridSpec {
        size_cells: default
            .size_cells
            .max(((width_m.max(height_m) + 2.0) / default.cell_m).ceil() as usize),
        ..default
    };
    let mut grid = OccupancyGrid::new(spec, [width_m / 2.0, height_m / 2.0]).map_err(map_err)?;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut boxes = Vec::with_capacity(objects);
    'rooms: for ry in 0..rooms_y {
        for rx in 0..rooms_x {
            let (x0, y0) = (rx as f32 * ROOM_SIDE_M, ry as f32 * ROOM_SIDE_M);
            for sx in SLOT_X_M {
                for sy in SLOT_Y_M {
                    if boxes.len() >= objects {
                        break 'rooms;
                    }
                    let label = CATEGORIES
                        .get(boxes.len() % CATEGORIES.len())
                        .copied()
                        .unwrap_or("box");
                    let (w, d, h) = (
                        rng.gen_range(0.35f32..0.6),
                        rng.gen_range(0.35f32..0.6),
                        rng.gen_range(0.4f32..1.0),
                    );
                    let (cx, cy) = (
                        x0 + sx + rng.gen_range(-0.1f32..0.1),
                        y0 + sy + rng.gen_range(-0.1f32..0.1),
                    );
                    boxes.push(SceneBox::new(
                        label,
                        [cx - w / 2.0, cy - d / 2.0, 0.0],
                        [cx + w / 2.0, cy + d / 2.0, h],
                    ));
                }
            }
        }
    }
    let (Some((gx0, gy0)), Some((gx1, gy1))) = (
        grid.world_to_cell([-WALL_HALF_M, -WALL_HALF_M]),
        grid.world_to_cell([width_m + WALL_HALF_M, height_m + WALL_HALF_M]),
    ) else {
        return Err(GraphError::InvalidConfig(
            "bench apartment does not fit the grid".into(),
        ));
    };
    for iy in gy0..=gy1 {
        for ix in gx0..=gx1 {
            let [x, y] = grid.cell_center_m(ix, iy);
            let wall_x = wall_at(x, y, width_m);
            let wall_y = wall_at(y, x, height_m);
            let furniture = boxes
                .iter()
                .any(|b| x >= b.min[0] && x <= b.max[0] && y >= b.min[1] && y <= b.max[1]);
            let cell = if wall_x || wall_y || furniture {
                Cell::Obstacle
            } else {
                Cell::Free
            };
            grid.set(ix, iy, cell);
        }
    }
    Ok((grid, boxes))
}

/// Rooms across and along: the 6 x 3 apartment while its 216 slots suffice (the bench's
/// 200-object graph), else the nearest to square that holds every object.
pub fn room_layout(objects: usize) -> (usize, usize) {
    let slots = SLOT_X_M.len() * SLOT_Y_M.len();
    let rooms = objects.div_ceil(slots);
    if rooms <= ROOMS_X * ROOMS_Y {
        return (ROOMS_X, ROOMS_Y);
    }
    let across = (rooms as f64).sqrt().ceil() as usize;
    (across, rooms.div_ceil(across))
}

/// Whether `(a, b)` lies in a wall across the `a` axis (walls every room side along `a`,
/// doors in the middle of inner walls).
fn wall_at(a: f32, b: f32, extent_m: f32) -> bool {
    let k = (a / ROOM_SIDE_M).round();
    let wall_a = k * ROOM_SIDE_M;
    if (a - wall_a).abs() > WALL_HALF_M {
        return false;
    }
    let outer = wall_a <= 0.0 || wall_a >= extent_m;
    let along = b.rem_euclid(ROOM_SIDE_M) - ROOM_SIDE_M / 2.0;
    outer || along.abs() > DOOR_HALF_M
}

/// Everything one timed `update` needs.
pub struct BenchScene {
    pub graph: OnlineGraph,
    pub frame: Frame,
    pub camera: Intrinsics,
    pub grid: OccupancyGrid,
    pub reasoner: EmbeddedReasoner,
    pub boxes: Vec<SceneBox>,
    /// Report of the untimed first update, which segmented the rooms.
    pub warm_report: UpdateReport,
}

impl BenchScene {
    /// One timed step: the bench frame again, as frame `i` (a new frame id, so it counts as
    /// a new observation of the objects it shows).
    pub fn step(&mut self, i: u64) -> UpdateReport {
        self.frame.seq = i;
        let report = self.graph.update(&self.frame, &self.camera, &self.grid, i);
        answer_graph_questions(&mut self.graph, &self.reasoner);
        report
    }
}

/// A graph of `objects` confirmed objects (relations answered by the embedded reasoner,
/// rooms segmented) and a 640x480 frame with up to `detections` masked detections of objects
/// already in the graph: the steady state of a long episode, where most detections
/// re-observe known objects.
pub fn bench_scene(objects: usize, detections: usize) -> Result<BenchScene, GraphError> {
    let reasoner = EmbeddedReasoner::builtin()
        .map_err(|e| GraphError::Vocabulary(format!("embedded reasoner: {e}")))?;
    let (grid, boxes) = apartment(objects, 7)?;
    let mut graph = OnlineGraph::new(GraphConfig::default())?;
    let seeded: Vec<(String, Vec<Point3<f32>>)> = boxes
        .iter()
        .map(|b| (b.label.clone(), b.surface_points(0.02)))
        .collect();
    graph.seed_objects(&seeded, 0);
    answer_graph_questions(&mut graph, &reasoner);
    let camera = Intrinsics::from_hfov(640, 480, ROOM_HFOV_RAD);
    // The middle of the first room's west wall, looking east across its furniture.
    let pose = Pose::horizontal([0.2, ROOM_SIDE_M / 2.0, CAMERA_HEIGHT_M], 0.0);
    let (depth, hits) = render_boxes(&camera, &pose, &boxes);
    let mut dets = detections_from_hits(&camera, &boxes, &hits, 200, 0.8);
    dets.truncate(detections);
    // A first update segments the rooms and re-judges every answered pair; the timed
    // updates after it see the steady state.
    let warm = frame(0, &camera, pose, depth.clone(), Vec::new());
    let warm_report = graph.update(&warm, &camera, &grid, 0);
    answer_graph_questions(&mut graph, &reasoner);
    let frame = frame(1, &camera, pose, depth, dets);
    Ok(BenchScene {
        graph,
        frame,
        camera,
        grid,
        reasoner,
        boxes,
        warm_report,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The 200-object bench keeps its 6 x 3 apartment; 1,000 objects get rooms enough, on a
    /// grid that holds them.
    #[test]
    fn the_apartment_grows_with_the_object_count() {
        assert_eq!(room_layout(200), (ROOMS_X, ROOMS_Y));
        assert_eq!(room_layout(1000), (10, 9));
        let (grid, boxes) = apartment(1000, 7).unwrap();
        assert_eq!(boxes.len(), 1000);
        for b in &boxes {
            assert!(grid.world_to_cell([b.max[0], b.max[1]]).is_some(), "{b:?}");
            assert!(grid.world_to_cell([b.min[0], b.min[1]]).is_some(), "{b:?}");
        }
    }
}
