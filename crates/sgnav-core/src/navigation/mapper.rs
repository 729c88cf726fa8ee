//! The mapper: the session's occupancy grid, built from depth frames. It creates the grid on
//! the first pose, marks where a forward step was blocked (from pose feedback: a step that
//! did not move the robot hit something) and where a path led that the robot could not step
//! onto (two full circles turned on the spot), integrates each frame's depth, and keeps the
//! robot's own disk free so it can always plan out.

use super::decision::Action;
use super::stuck::{StuckDetector, StuckParams};
use crate::geom::{Intrinsics, PlanarPose, distance_m};
use crate::mapping::{DepthView, GridSpec, IntegrateParams, Integrator, OccupancyGrid};
use crate::perception::Frame;

/// Obstacle disk stamped where a forward step was blocked.
const COLLISION_MARK_RADIUS_M: f32 = 0.08;
/// Forward steps without progress before the current target is given up.
const STUCK_STEPS_BEFORE_GIVING_UP: usize = 3;
/// Turns without a step that moved before the target is given up: two full circles at 30°,
/// more than the initial look-around plus any re-alignment ever needs.
const TURNS_IN_PLACE_BEFORE_GIVING_UP: usize = 24;
/// The aim closed after turning out is the first path point this far past the robot's
/// radius: more than the stamp's radius, so that keeping the robot's own disk free does not
/// erase the stamp again.
const AIM_BEYOND_M: f32 = 0.1;

#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct MapperParams {
    pub grid: GridSpec,
    pub integrate: IntegrateParams,
    pub camera: Intrinsics,
    pub agent_radius_m: f32,
    pub camera_height_m: f32,
    pub forward_step_m: f32,
    pub collision_threshold_m: f32,
}

/// What one frame did to the map.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct MapUpdate {
    /// The last forward steps made no progress, or the agent has turned on the spot for two
    /// full circles: whatever it was driving to should be given up.
    pub stuck: bool,
}

#[derive(Clone, serde::Serialize, serde::Deserialize)]
pub struct Mapper {
    p: MapperParams,
    grid: Option<OccupancyGrid>,
    /// Scratch between frames only (a ray cache that is a function of the camera and the
    /// stride, and per-column buffers refilled by every frame), so snapshots leave it out and
    /// a restored mapper starts with an empty one.
    #[serde(skip)]
    integrator: Integrator,
    stuck: StuckDetector,
    /// Pose and action of the previous frame, to judge its outcome.
    last: Option<(PlanarPose, Action)>,
    /// Where the previous decision's path left the robot's disk: the point it could not step
    /// towards when it keeps turning on the spot.
    aim_m: Option<[f32; 2]>,
}

impl Mapper {
    pub fn new(p: MapperParams) -> Self {
        Self {
            stuck: StuckDetector::new(StuckParams {
                min_forward_progress_m: p.collision_threshold_m,
                forward_step_m: p.forward_step_m,
            }),
            p,
            grid: None,
            integrator: Integrator::new(),
            last: None,
            aim_m: None,
        }
    }

    pub fn grid(&self) -> Option<&OccupancyGrid> {
        self.grid.as_ref()
    }

    /// Checks a mapper rebuilt from a snapshot against `fresh`, a new one from the same
    /// navigator parameters: the same parameters (its own and its stuck detector's), and a
    /// grid, if any, of the shape those parameters give
    /// (see [`OccupancyGrid::check_shape`]).
    pub(crate) fn check_saved(&self, fresh: &Mapper) -> Result<(), &'static str> {
        if self.p != fresh.p || self.stuck.params() != fresh.stuck.params() {
            return Err("mapper parameters differ from the navigator's");
        }
        let Some(grid) = &self.grid else {
            return Ok(());
        };
        grid.check_shape()?;
        let spec = grid.spec();
        if spec.size_cells != self.p.grid.size_cells
            || spec.cell_m.to_bits() != self.p.grid.cell_m.to_bits()
            || grid.inflation_radius_m().to_bits() != self.p.agent_radius_m.to_bits()
        {
            return Err("grid spec or inflation differs from the mapper's parameters");
        }
        Ok(())
    }

    /// Remembers the action decided at `pose`, to judge its outcome on the next frame, and
    /// the first point of the decision's `path_m` past the robot's disk (see [`AIM_BEYOND_M`]).
    pub fn record_action(&mut self, pose: PlanarPose, action: Action, path_m: &[[f64; 2]]) {
        self.last = Some((pose, action));
        let beyond_m = self.p.agent_radius_m + AIM_BEYOND_M;
        self.aim_m = path_m
            .iter()
            .map(|p| [p[0] as f32, p[1] as f32])
            .find(|&p| distance_m(p, pose.xy_m) > beyond_m);
    }

    /// Integrates one frame taken at `pose`. Fails (with a message for the client) when the
    /// grid cannot be created or the agent left it.
    pub fn update(&mut self, frame: &Frame, pose: PlanarPose) -> Result<MapUpdate, String> {
        if self.grid.is_none() {
            let grid = OccupancyGrid::with_inflation(self.p.grid, pose.xy_m, self.p.agent_radius_m)
                .map_err(|e| format!("cannot create the map: {e}"))?;
            self.grid = Some(grid);
        }
        let Some(grid) = self.grid.as_mut() else {
            return Err("map unavailable".to_string());
        };
        if grid.world_to_cell(pose.xy_m).is_none() {
            return Err(format!(
                "the agent at ({:.2}, {:.2}) left the {:.0} m map; open a new session",
                pose.xy_m[0],
                pose.xy_m[1],
                grid.spec().size_cells as f32 * grid.cell_m()
            ));
        }
        let mut update = MapUpdate::default();
        if let Some((before, action)) = self.last {
            let report = self.stuck.update(before, action, pose);
            if let Some(p) = report.collision_point_m {
                stamp_obstacle(grid, p, COLLISION_MARK_RADIUS_M);
            }
            let turned_out = report.turns_in_place >= TURNS_IN_PLACE_BEFORE_GIVING_UP;
            if turned_out && let Some(aim) = self.aim_m {
                // The planner keeps routing through a gap the controller will not step into
                // (the planner tests cell centres, the controller the robot's disk against
                // whole cells): closing the gap's entrance on the map makes the next plan
                // go around it, or give up what lies only beyond it.
                stamp_obstacle(grid, aim, COLLISION_MARK_RADIUS_M);
            }
            if report.no_progress_steps >= STUCK_STEPS_BEFORE_GIVING_UP || turned_out {
                update.stuck = true;
                self.stuck.reset();
            }
        }
        let view = DepthView {
            intrinsics: self.p.camera,
            pose: frame.pose,
            depth_m: &frame.depth.depth_m,
            floor_z_m: frame.pose.position().z - self.p.camera_height_m,
        };
        self.integrator
            .integrate(grid, &view, &self.p.integrate)
            .map_err(|e| format!("depth integration failed: {e}"))?;
        grid.force_free_disk(pose.xy_m, self.p.agent_radius_m);
        Ok(update)
    }
}

fn stamp_obstacle(grid: &mut OccupancyGrid, center_m: [f32; 2], radius_m: f32) {
    let cell_m = grid.cell_m();
    let r = (radius_m / cell_m).ceil() as i64;
    for dy in -r..=r {
        for dx in -r..=r {
            let p = [
                center_m[0] + dx as f32 * cell_m,
                center_m[1] + dy as f32 * cell_m,
            ];
            if distance_m(p, center_m) <= radius_m + 1e-4 {
                grid.mark_obstacle_at(p);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geom::Pose;
    use crate::mapping::Cell;
    use crate::mapping::bench_support::{CAMERA_HEIGHT_M, room_frame};
    use crate::perception::DepthImage;

    fn mapper(k: Intrinsics) -> Mapper {
        Mapper::new(MapperParams {
            grid: GridSpec {
                size_cells: 200,
                cell_m: 0.05,
            },
            integrate: IntegrateParams::default(),
            camera: k,
            agent_radius_m: 0.18,
            camera_height_m: CAMERA_HEIGHT_M,
            forward_step_m: 0.25,
            collision_threshold_m: 0.08,
        })
    }

    fn frame(pose: Pose, k: &Intrinsics, depth_m: Vec<f32>) -> Frame {
        Frame {
            seq: 1,
            timestamp_s: 0.0,
            pose,
            depth: DepthImage {
                width: k.width,
                height: k.height,
                depth_m,
            },
            rgb: None,
            detections: Vec::new(),
        }
    }

    fn planar(pose: &Pose) -> PlanarPose {
        PlanarPose {
            xy_m: [pose.position().x, pose.position().y],
            yaw_rad: pose.yaw_rad(),
        }
    }

    #[test]
    fn builds_the_grid_from_depth_and_keeps_the_agent_free() {
        let (k, pose, depth) = room_frame(64, 48);
        let mut m = mapper(k);
        assert!(m.grid().is_none());
        let up = m.update(&frame(pose, &k, depth), planar(&pose)).unwrap();
        assert!(!up.stuck);
        let g = m.grid().unwrap();
        let count = |c: Cell| {
            (0..200)
                .flat_map(|x| (0..200).map(move |y| (x, y)))
                .filter(|&(x, y)| g.get(x, y) == Some(c))
                .count()
        };
        assert!(count(Cell::Obstacle) > 20, "the room's wall is mapped");
        assert!(count(Cell::Free) > 200, "the floor in view is free");
        let (ax, ay) = g.world_to_cell(planar(&pose).xy_m).unwrap();
        assert_eq!(g.get(ax, ay), Some(Cell::Free));
    }

    #[test]
    fn a_blocked_step_is_stamped_and_three_give_up() {
        let (k, pose, depth) = room_frame(32, 24);
        let mut m = mapper(k);
        let here = planar(&pose);
        m.update(&frame(pose, &k, depth.clone()), here).unwrap();
        let mut stuck = Vec::new();
        for _ in 0..3 {
            m.record_action(here, Action::MoveForward, &[]);
            stuck.push(
                m.update(&frame(pose, &k, depth.clone()), here)
                    .unwrap()
                    .stuck,
            );
        }
        assert_eq!(stuck, vec![false, false, true]);
        let (s, c) = here.yaw_rad.sin_cos();
        let ahead = [here.xy_m[0] + 0.25 * c, here.xy_m[1] + 0.25 * s];
        let g = m.grid().unwrap();
        let (x, y) = g.world_to_cell(ahead).unwrap();
        assert_eq!(g.get(x, y), Some(Cell::Obstacle));
    }

    #[test]
    fn turning_out_on_the_spot_closes_the_path_it_could_not_take() {
        let (k, pose, depth) = room_frame(32, 24);
        let mut m = mapper(k);
        let here = planar(&pose);
        m.update(&frame(pose, &k, depth.clone()), here).unwrap();
        let (s, c) = here.yaw_rad.sin_cos();
        let along = |d: f32| [here.xy_m[0] + d * c, here.xy_m[1] + d * s];
        // Path points 0.15 m (inside the disk plus margin) and 0.35 m ahead.
        let path: Vec<[f64; 2]> = [along(0.15), along(0.35)]
            .iter()
            .map(|p| [f64::from(p[0]), f64::from(p[1])])
            .collect();
        let mut stuck = Vec::new();
        for _ in 0..TURNS_IN_PLACE_BEFORE_GIVING_UP {
            m.record_action(here, Action::TurnLeft, &path);
            stuck.push(
                m.update(&frame(pose, &k, depth.clone()), here)
                    .unwrap()
                    .stuck,
            );
        }
        assert_eq!(stuck.iter().filter(|s| **s).count(), 1);
        assert_eq!(stuck.last(), Some(&true));
        let g = m.grid().unwrap();
        let (x, y) = g.world_to_cell(along(0.35)).unwrap();
        assert_eq!(g.get(x, y), Some(Cell::Obstacle), "the aim is closed");
        let (x, y) = g.world_to_cell(along(0.15)).unwrap();
        assert_ne!(
            g.get(x, y),
            Some(Cell::Obstacle),
            "the robot's own disk stays free"
        );
    }

    #[test]
    fn leaving_the_map_is_an_error() {
        let (k, pose, depth) = room_frame(16, 12);
        let mut m = mapper(k);
        m.update(&frame(pose, &k, depth.clone()), planar(&pose))
            .unwrap();
        let far = PlanarPose {
            xy_m: [40.0, 0.0],
            yaw_rad: 0.0,
        };
        let e = m.update(&frame(pose, &k, depth), far).unwrap_err();
        assert!(e.contains("left the"), "{e}");
    }
}
