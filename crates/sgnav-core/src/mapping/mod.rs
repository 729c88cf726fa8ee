//! Top-down occupancy mapping and planning: depth frames go in; frontiers, geodesic distance
//! fields and paths come out.
//!
//! Everything works in grid cells internally and in world metres at the API boundary, so the
//! caller never has to know the grid's origin.

pub mod bench_support;
mod bucket_queue;
pub mod fmm;
pub mod frontier;
pub mod grid;
pub mod integrate;
mod narrow_band;
pub mod path;
mod ray2d;

pub use fmm::{BoolMask, DistanceField, FmmSolver, FmmWorkspace, MarchStats, TraversableMask};
pub use frontier::{Frontier, find_frontiers};
pub use grid::{Cell, CellRect, DEFAULT_INFLATION_RADIUS_M, GridGeometry, GridSpec, OccupancyGrid};
pub use integrate::{
    DepthView, IntegrateParams, IntegrateStats, Integrator, RayCache, integrate_depth,
};
pub use path::{
    DEFAULT_WAYPOINT_SPACING_M, extract_path, plan_path, resample_path, segment_is_clear,
    simplify_path,
};

/// Errors of the mapping module; every variant is a caller mistake that we refuse instead of
/// silently producing a wrong map.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MappingError {
    #[error("invalid grid spec: {0}")]
    InvalidGridSpec(&'static str),
    #[error("invalid parameter: {0}")]
    InvalidParam(&'static str),
    #[error("depth buffer has {got} values, intrinsics need {expected}")]
    DepthSizeMismatch { expected: usize, got: usize },
    #[error("mask buffer has {got} values, dimensions need {expected}")]
    MaskSizeMismatch { expected: usize, got: usize },
    #[error("cell ({ix}, {iy}) is outside the grid")]
    CellOutOfRange { ix: usize, iy: usize },
}
