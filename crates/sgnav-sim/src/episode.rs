//! ObjectNav episodes on a house: seeded start poses on the reachable free space, a goal
//! category present in the house, and the optimal path length to where the goal counts as
//! reached.
//!
//! **Success rule.** A `stop` succeeds when the agent is within the success distance
//! (1.0 m) of a goal instance's footprint *geodesically*: along a path through the free
//! space at the agent's radius (the ground-truth grid), followed by one straight segment
//! from a free cell to the nearest point of the footprint that crosses no wall. Furniture
//! may be reached over (a plant on a table counts from the table's edge); a wall may not
//! (a toilet on the other side of a bathroom wall does not count from the hallway). The
//! straight-line figure of earlier versions is kept as an extra, labelled column.
//!
//! The optimal path length is the geodesic from the start to the nearest cell where a
//! `stop` would succeed. All geodesics come from the simulator's own planner
//! ([`super::geodesic`]), never the service's.

use super::geodesic::GeodesicField;
use super::grid::{GroundTruthGrid, blocks_agent};
use super::render::Renderer;
use super::scene::{House, OrientedBox, SceneError};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::sync::OnceLock;

/// HM3D's ObjectNav goal categories.
pub const HM3D_GOALS: [&str; 6] = ["chair", "bed", "plant", "toilet", "tv", "sofa"];

pub const GT_CELL_M: f64 = 0.05;
pub const AGENT_RADIUS_M: f64 = 0.18;
pub const MIN_GEODESIC_M: f64 = 1.0;
pub const MAX_GEODESIC_M: f64 = 30.0;
/// Half the side of the service's default map (800 cells of 5 cm, centred on the first
/// pose), less a margin: episodes start only where the whole house fits in that map.
pub const MAP_HALF_EXTENT_M: f64 = 19.5;
/// The oracle aims this far inside the success distance and stops 0.05 m later, so that
/// grid rounding never turns its stop into a failure.
pub const ORACLE_AIM_MARGIN_M: f64 = 0.15;
pub const ORACLE_STOP_MARGIN_M: f64 = 0.1;
/// The oracle plans on free space with this much more clearance than the agent needs: a
/// robot that turns in 30° steps cannot thread a gap barely wider than itself.
pub const ORACLE_CLEARANCE_M: f64 = 0.06;
pub const ORACLE_TIGHT_COST: f32 = 4.0;

/// The rule `results.json` states for success.
pub const SUCCESS_RULE: &str = "stop with the agent within success_distance_m of a goal instance's footprint, measured geodesically: through the ground-truth free space at the agent's radius (0.18 m, 5 cm grid, 32-neighbour Dijkstra), then one straight segment from a free cell to the footprint's nearest point that crosses no wall";

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Episode {
    pub id: String,
    pub house_id: String,
    pub goal: String,
    pub start_xy_m: [f64; 2],
    pub start_yaw_rad: f64,
    /// Geodesic distance from the start to the nearest cell where a stop succeeds.
    pub optimal_m: f64,
    /// Seeds the detector and depth noise of this episode.
    pub seed: u64,
}

/// Where one goal category counts as reached, and how far every cell is from there.
pub struct GoalRegion {
    /// Geodesic distance to the nearest footprint of the category, up to the success
    /// distance (unreached beyond it).
    to_footprint: GeodesicField,
    /// Geodesic distance to the nearest cell where a stop succeeds.
    to_success: GeodesicField,
    /// Like `to_success`, to cells [`ORACLE_AIM_MARGIN_M`] inside the success distance.
    to_oracle_aim: OnceLock<GeodesicField>,
    success_cells: usize,
}

/// A house ready to simulate: geometry, ground-truth free space and a renderer.
pub struct HouseEnv {
    pub house: House,
    pub grid: GroundTruthGrid,
    pub renderer: Renderer,
    pub success_m: f64,
    /// Cells of the largest connected free-space component (where starts are drawn).
    main_component: Vec<usize>,
    goals: BTreeMap<String, GoalRegion>,
}

impl HouseEnv {
    /// Prepares the house, with goal regions for every HM3D goal category it holds.
    pub fn new(house: House, success_m: f64) -> Result<Self, SceneError> {
        house.validate()?;
        if !(success_m.is_finite() && success_m > 0.0) {
            return Err(SceneError::Config {
                what: format!("success distance {success_m} m must be finite and > 0"),
            });
        }
        let grid = house.free_space_grid(GT_CELL_M, AGENT_RADIUS_M)?;
        let (labels, count) = grid.connected_components();
        let mut sizes = vec![0usize; count as usize + 1];
        for &l in &labels {
            if let Some(s) = sizes.get_mut(l as usize) {
                *s += 1;
            }
        }
        // Label 0 is "not traversable".
        let main = sizes
            .iter()
            .enumerate()
            .skip(1)
            .max_by_key(|(_, s)| **s)
            .map(|(l, _)| l as u32)
            .unwrap_or(0);
        let main_component = labels
            .iter()
            .enumerate()
            .filter(|(_, l)| **l == main && main != 0)
            .map(|(i, _)| i)
            .collect();
        let renderer = Renderer::new(&house);
        let mut env = Self {
            house,
            grid,
            renderer,
            success_m,
            main_component,
            goals: BTreeMap::new(),
        };
        for goal in HM3D_GOALS {
            if let Some(region) = env.goal_region(goal) {
                env.goals.insert(goal.to_string(), region);
            }
        }
        Ok(env)
    }

    pub fn instances(&self, category: &str) -> Vec<OrientedBox> {
        self.house
            .objects
            .iter()
            .filter(|o| o.category == category)
            .map(|o| o.as_box())
            .collect()
    }

    /// Top-down straight-line distance from `xy` to the nearest instance of `category`'s
    /// footprint (the old success measure, reported as an extra column).
    pub fn distance_to_category_m(&self, category: &str, xy: [f64; 2]) -> Option<f64> {
        self.instances(category)
            .iter()
            .map(|b| b.footprint_distance_m(xy))
            .min_by(f64::total_cmp)
    }

    /// The goal region of `category`, or `None` when no instance can be reached.
    fn goal_region(&self, category: &str) -> Option<GoalRegion> {
        let walls: Vec<OrientedBox> = self
            .house
            .walls
            .iter()
            .flat_map(|w| w.solid_boxes())
            .filter(blocks_agent)
            .collect();
        let reach = self.success_m;
        let mut seeds: BTreeMap<usize, f64> = BTreeMap::new();
        for b in self.instances(category) {
            let (lo, hi) = b.footprint_bounds_m();
            for (ix, iy) in self.cells_in(
                [lo[0] - reach, lo[1] - reach],
                [hi[0] + reach, hi[1] + reach],
            ) {
                if !self.grid.traversable(ix, iy) {
                    continue;
                }
                let c = self.grid.cell_center(ix, iy);
                let q = b.footprint_nearest_m(c);
                let straight = (c[0] - q[0]).hypot(c[1] - q[1]);
                if straight > reach || walls.iter().any(|w| w.footprint_crossed_by(c, q)) {
                    continue;
                }
                let i = iy * self.grid.width + ix;
                let e = seeds.entry(i).or_insert(straight);
                *e = e.min(straight);
            }
        }
        if seeds.is_empty() {
            return None;
        }
        let seeds: Vec<(usize, f64)> = seeds.into_iter().collect();
        let to_footprint = GeodesicField::solve(&self.grid, &seeds, reach);
        let success = self.cells_within(&to_footprint, reach);
        if success.is_empty() {
            return None;
        }
        let success_cells = success.len();
        let to_success = GeodesicField::solve(&self.grid, &success, f64::INFINITY);
        Some(GoalRegion {
            to_footprint,
            to_success,
            to_oracle_aim: OnceLock::new(),
            success_cells,
        })
    }

    /// Traversable cells whose distance in `field` is at most `max_m`, as zero-cost seeds.
    fn cells_within(&self, field: &GeodesicField, max_m: f64) -> Vec<(usize, f64)> {
        let mut out = Vec::new();
        for iy in 0..self.grid.height {
            for ix in 0..self.grid.width {
                if self.grid.traversable(ix, iy)
                    && field.distance_m(ix, iy).is_some_and(|d| d <= max_m)
                {
                    out.push((iy * self.grid.width + ix, 0.0));
                }
            }
        }
        out
    }

    /// Cells whose centres may lie in `[lo, hi]`, clamped to the grid.
    fn cells_in(&self, lo: [f64; 2], hi: [f64; 2]) -> impl Iterator<Item = (usize, usize)> + use<> {
        let clamp = |v: f64, origin: f64, n: usize| -> usize {
            let i = ((v - origin) / self.grid.cell_m).floor();
            if i <= 0.0 { 0 } else { (i as usize).min(n) }
        };
        let (x0, x1) = (
            clamp(lo[0], self.grid.origin_m[0], self.grid.width),
            (clamp(hi[0], self.grid.origin_m[0], self.grid.width) + 1).min(self.grid.width),
        );
        let (y0, y1) = (
            clamp(lo[1], self.grid.origin_m[1], self.grid.height),
            (clamp(hi[1], self.grid.origin_m[1], self.grid.height) + 1).min(self.grid.height),
        );
        (y0..y1).flat_map(move |iy| (x0..x1).map(move |ix| (ix, iy)))
    }

    /// Cells from which a stop would count for `category`.
    pub fn success_cell_count(&self, category: &str) -> usize {
        self.goals.get(category).map_or(0, |g| g.success_cells)
    }

    /// Geodesic distance (see the module doc) from `xy` to the nearest footprint of
    /// `category`, when it is within the success distance.
    pub fn goal_distance_m(&self, category: &str, xy: [f64; 2]) -> Option<f64> {
        let (ix, iy) = self.grid.world_to_cell(xy)?;
        self.goals.get(category)?.to_footprint.distance_m(ix, iy)
    }

    /// Whether a `stop` at `xy` succeeds for `category`.
    pub fn is_success(&self, category: &str, xy: [f64; 2]) -> bool {
        self.goal_distance_m(category, xy)
            .is_some_and(|d| d <= self.success_m)
    }

    /// Geodesic distance from `xy` to the nearest cell where a stop succeeds.
    pub fn geodesic_to_success_m(&self, category: &str, xy: [f64; 2]) -> Option<f64> {
        let (ix, iy) = self.grid.world_to_cell(xy)?;
        self.goals.get(category)?.to_success.distance_m(ix, iy)
    }

    /// The oracle's field: toward cells [`ORACLE_AIM_MARGIN_M`] inside the success distance,
    /// with moves through cells closer than [`ORACLE_CLEARANCE_M`] beyond the agent radius to
    /// an obstacle costing [`ORACLE_TIGHT_COST`] times their length, so that it keeps clear
    /// of gaps it cannot thread where a way round exists.
    pub fn oracle_field(&self, category: &str) -> Option<&GeodesicField> {
        let region = self.goals.get(category)?;
        Some(region.to_oracle_aim.get_or_init(|| {
            let aim = self.cells_within(&region.to_footprint, self.success_m - ORACLE_AIM_MARGIN_M);
            let weight: Option<Vec<f32>> = self
                .house
                .free_space_grid(GT_CELL_M, AGENT_RADIUS_M + ORACLE_CLEARANCE_M)
                .ok()
                .filter(|g| g.width == self.grid.width && g.height == self.grid.height)
                .map(|roomy| {
                    roomy
                        .mask()
                        .iter()
                        .map(|&free| if free { 1.0 } else { ORACLE_TIGHT_COST })
                        .collect()
                });
            GeodesicField::solve_weighted(&self.grid, &aim, f64::INFINITY, weight.as_deref())
        }))
    }

    /// Whether the house fits in the service's map when the first pose is at `xy`.
    fn fits_map_from(&self, xy: [f64; 2]) -> bool {
        self.house.floor_bounds_m().is_some_and(|(lo, hi)| {
            (0..2).all(|k| xy[k] - lo[k] <= MAP_HALF_EXTENT_M && hi[k] - xy[k] <= MAP_HALF_EXTENT_M)
        })
    }

    /// Whether a disk agent centred at `xy` is collision-free.
    pub fn free_at(&self, xy: [f64; 2]) -> bool {
        self.grid
            .world_to_cell(xy)
            .is_some_and(|(ix, iy)| self.grid.traversable(ix, iy))
    }

    /// What a disk agent at `xy` overlaps: "wall", an object category, or "outside".
    pub fn what_blocks(&self, xy: [f64; 2], radius_m: f64) -> String {
        let object = self
            .house
            .objects
            .iter()
            .map(|o| (o.as_box(), o.category.as_str()))
            .filter(|(b, _)| super::grid::blocks_agent(b))
            .map(|(b, c)| (b.footprint_distance_m(xy), c))
            .filter(|(d, _)| *d < radius_m)
            .min_by(|a, b| a.0.total_cmp(&b.0));
        let wall = self
            .house
            .walls
            .iter()
            .flat_map(|w| w.solid_boxes())
            .filter(super::grid::blocks_agent)
            .map(|b| b.footprint_distance_m(xy))
            .filter(|d| *d < radius_m)
            .min_by(f64::total_cmp);
        match (object, wall) {
            (Some((od, c)), Some(wd)) if od <= wd => c.to_string(),
            (Some((_, c)), None) => c.to_string(),
            (_, Some(_)) => "wall".to_string(),
            (None, None) => "outside".to_string(),
        }
    }

    /// Draws `count` episodes, cycling through the HM3D goals present in the house. Starts
    /// lie on the largest connected free space, where the whole house fits in the service's
    /// map, with a geodesic to the goal region between [`MIN_GEODESIC_M`] and
    /// [`MAX_GEODESIC_M`].
    pub fn sample_episodes(&self, count: usize, seed: u64) -> Vec<Episode> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut goals: Vec<&str> = HM3D_GOALS
            .iter()
            .copied()
            .filter(|g| self.goals.contains_key(*g))
            .collect();
        // A seeded order, so houses do not all start with "chair".
        for i in (1..goals.len()).rev() {
            let j = rng.gen_range(0..=i);
            goals.swap(i, j);
        }
        let mut out = Vec::new();
        if goals.is_empty() || self.main_component.is_empty() {
            return out;
        }
        let mut attempts = 0;
        while out.len() < count && attempts < count * 60 {
            attempts += 1;
            let goal = goals[out.len() % goals.len()];
            let cell = self.main_component[rng.gen_range(0..self.main_component.len())];
            let (ix, iy) = (cell % self.grid.width, cell / self.grid.width);
            let start = self.grid.cell_center(ix, iy);
            let yaw = rng.gen_range(-std::f64::consts::PI..std::f64::consts::PI);
            if !self.fits_map_from(start) {
                continue;
            }
            let Some(d) = self.geodesic_to_success_m(goal, start) else {
                continue;
            };
            if !(MIN_GEODESIC_M..=MAX_GEODESIC_M).contains(&d) {
                continue;
            }
            let n = out.len();
            out.push(Episode {
                id: format!("{}-{:02}", self.house.id, n),
                house_id: self.house.id.clone(),
                goal: goal.to_string(),
                start_xy_m: start,
                start_yaw_rad: yaw,
                optimal_m: d,
                seed: seed.wrapping_mul(1_000_003).wrapping_add(n as u64),
            });
        }
        out
    }
}
