//! ObjectNav episodes on a house: seeded start poses on the reachable free space, a goal
//! category present in the house, and the optimal path length to the nearest instance.
//!
//! An instance is reached from any traversable cell whose centre is within the success
//! distance (top-down, to the object's footprint); the optimal path length is the fast
//! marching geodesic from the start to the nearest such cell.

use super::grid::GroundTruthGrid;
use super::render::Renderer;
use super::scene::{House, OrientedBox, SceneError};
use crate::mapping::{BoolMask, DistanceField};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

/// HM3D's ObjectNav goal categories.
pub const HM3D_GOALS: [&str; 6] = ["chair", "bed", "plant", "toilet", "tv", "sofa"];

pub const GT_CELL_M: f64 = 0.05;
pub const AGENT_RADIUS_M: f64 = 0.18;
pub const MIN_GEODESIC_M: f64 = 1.0;
pub const MAX_GEODESIC_M: f64 = 30.0;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Episode {
    pub id: String,
    pub house_id: String,
    pub goal: String,
    pub start_xy_m: [f64; 2],
    pub start_yaw_rad: f64,
    /// Geodesic distance from the start to the nearest goal viewpoint.
    pub optimal_m: f64,
    /// Seeds the detector and depth noise of this episode.
    pub seed: u64,
}

/// A house ready to simulate: geometry, ground-truth free space and a renderer.
pub struct HouseEnv {
    pub house: House,
    pub grid: GroundTruthGrid,
    pub renderer: Renderer,
    /// Cells of the largest connected free-space component (where starts are drawn).
    main_component: Vec<usize>,
}

impl HouseEnv {
    pub fn new(house: House) -> Result<Self, SceneError> {
        house.validate()?;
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
        Ok(Self {
            house,
            grid,
            renderer,
            main_component,
        })
    }

    pub fn instances(&self, category: &str) -> Vec<OrientedBox> {
        self.house
            .objects
            .iter()
            .filter(|o| o.category == category)
            .map(|o| o.as_box())
            .collect()
    }

    /// Top-down distance from `xy` to the nearest instance of `category`'s footprint.
    pub fn distance_to_category_m(&self, category: &str, xy: [f64; 2]) -> Option<f64> {
        self.instances(category)
            .iter()
            .map(|b| b.footprint_distance_m(xy))
            .min_by(f64::total_cmp)
    }

    /// Traversable cells from which an instance of `category` counts as reached.
    pub fn viewpoints(&self, category: &str, success_m: f64) -> Vec<(usize, usize)> {
        let boxes = self.instances(category);
        let mut out = Vec::new();
        for b in &boxes {
            let (lo, hi) = b.footprint_bounds_m();
            let (Some(c0), Some(c1)) = (
                self.grid
                    .world_to_cell([lo[0] - success_m, lo[1] - success_m]),
                self.grid
                    .world_to_cell([hi[0] + success_m, hi[1] + success_m]),
            ) else {
                // Near the border: fall back to the whole grid for this instance.
                for iy in 0..self.grid.height {
                    for ix in 0..self.grid.width {
                        if self.grid.traversable(ix, iy)
                            && b.footprint_distance_m(self.grid.cell_center(ix, iy)) <= success_m
                        {
                            out.push((ix, iy));
                        }
                    }
                }
                continue;
            };
            for iy in c0.1..=c1.1 {
                for ix in c0.0..=c1.0 {
                    if self.grid.traversable(ix, iy)
                        && b.footprint_distance_m(self.grid.cell_center(ix, iy)) <= success_m
                    {
                        out.push((ix, iy));
                    }
                }
            }
        }
        out.sort_unstable();
        out.dedup();
        out
    }

    fn distance_field(&self, from_xy: [f64; 2]) -> Option<DistanceField> {
        let source = self.grid.world_to_cell(from_xy)?;
        let mask = BoolMask::new(
            self.grid.width,
            self.grid.height,
            self.grid.cell_m as f32,
            [self.grid.origin_m[0] as f32, self.grid.origin_m[1] as f32],
            self.grid.mask(),
        )
        .ok()?;
        DistanceField::compute(&mask, source, None).ok()
    }

    /// Geodesic distance from `from_xy` to the nearest of `viewpoints`.
    pub fn geodesic_to(&self, from_xy: [f64; 2], viewpoints: &[(usize, usize)]) -> Option<f64> {
        let field = self.distance_field(from_xy)?;
        viewpoints
            .iter()
            .filter_map(|&(ix, iy)| field.distance_m(ix, iy))
            .min_by(f32::total_cmp)
            .map(f64::from)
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

    /// Draws `count` episodes, cycling through the HM3D goals present in the house.
    pub fn sample_episodes(&self, count: usize, seed: u64, success_m: f64) -> Vec<Episode> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut goals: Vec<(&str, Vec<(usize, usize)>)> = HM3D_GOALS
            .iter()
            .map(|g| (*g, self.viewpoints(g, success_m)))
            .filter(|(_, v)| !v.is_empty())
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
            let (goal, viewpoints) = &goals[out.len() % goals.len()];
            let cell = self.main_component[rng.gen_range(0..self.main_component.len())];
            let (ix, iy) = (cell % self.grid.width, cell / self.grid.width);
            let start = self.grid.cell_center(ix, iy);
            let yaw = rng.gen_range(-std::f64::consts::PI..std::f64::consts::PI);
            let Some(d) = self.geodesic_to(start, viewpoints) else {
                continue;
            };
            if !(MIN_GEODESIC_M..=MAX_GEODESIC_M).contains(&d) {
                continue;
            }
            let n = out.len();
            out.push(Episode {
                id: format!("{}-{:02}", self.house.id, n),
                house_id: self.house.id.clone(),
                goal: (*goal).to_string(),
                start_xy_m: start,
                start_yaw_rad: yaw,
                optimal_m: d,
                seed: seed.wrapping_mul(1_000_003).wrapping_add(n as u64),
            });
        }
        out
    }
}
