//! The local controller: turns a planned path into the next discrete action. Among the
//! headings reachable by whole turns, the one closest to the path direction whose forward
//! step is free on the map is chosen; the agent turns toward it, or steps when already on
//! it. Because the choice depends only on the position, the heading and the path, it cannot
//! oscillate between a planner's heading and a blocked step.
//!
//! A robot can stand closer to a mapped obstacle than its radius (after a bump, or in a
//! doorway whose jambs the map has thickened); the planner lets it leave that disk, and so
//! does the controller: a step the disk test blocks is still taken when no point of it comes
//! nearer to any obstacle than the robot already is. Without that, every heading is blocked
//! there and the robot turns left and right on the spot until its step budget runs out.

use super::decision::Action;
use crate::geom::{PlanarPose, distance_m, wrap_angle_rad};
use crate::mapping::{Cell, OccupancyGrid};

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ControllerParams {
    pub forward_step_m: f32,
    pub turn_rad: f32,
    /// Aim this far down the path, so that the staircase of grid paths and small lateral
    /// offsets do not cause a turn at every waypoint.
    pub lookahead_m: f32,
    /// Within this of the path direction the agent keeps going: with 30° turns the best
    /// heading can sit 15° off, and hesitating between two equal ones goes nowhere.
    pub heading_tolerance_rad: f32,
    /// The agent's radius: its footprint is a disk.
    pub agent_radius_m: f32,
}

/// The next action along `path`; at the end of the path (closer than `arrived_m` to its last
/// point) the agent turns to face `face` (or turns left on the spot without one). An empty
/// path turns left, to look for a way.
pub fn follow(
    grid: Option<&OccupancyGrid>,
    p: &ControllerParams,
    pose: PlanarPose,
    path: &[[f32; 2]],
    face: Option<[f32; 2]>,
    arrived_m: f32,
) -> Action {
    let turn_toward = |xy: [f32; 2]| {
        let bearing = (xy[1] - pose.xy_m[1]).atan2(xy[0] - pose.xy_m[0]);
        if wrap_angle_rad(bearing - pose.yaw_rad) > 0.0 {
            Action::TurnLeft
        } else {
            Action::TurnRight
        }
    };
    let Some(&goal) = path.last() else {
        return Action::TurnLeft;
    };
    if distance_m(pose.xy_m, goal) < arrived_m {
        return match face {
            Some(c) => turn_toward(c),
            None => Action::TurnLeft,
        };
    }
    let aim = path
        .iter()
        .find(|q| distance_m(**q, pose.xy_m) >= p.lookahead_m)
        .copied()
        .unwrap_or(goal);
    let desired = (aim[1] - pose.xy_m[1]).atan2(aim[0] - pose.xy_m[0]);
    let step_ok = |heading: f32| {
        !forward_blocked(grid, p, pose.xy_m, heading)
            || forward_escapes(grid, p, pose.xy_m, heading)
    };
    if wrap_angle_rad(pose.yaw_rad - desired).abs() <= p.heading_tolerance_rad
        && step_ok(pose.yaw_rad)
    {
        return Action::MoveForward;
    }
    // Every heading near the path failing the disk test, the planner's own, coarser test
    // (cell centres beyond the radius) found the path, so a step that passes it is taken
    // rather than all of them refused.
    let best = best_turn(p, pose.yaw_rad, desired, step_ok).or_else(|| {
        best_turn(p, pose.yaw_rad, desired, |heading| {
            forward_on_planner_cells(grid, p, pose.xy_m, heading)
        })
    });
    match best {
        Some((0, _)) => Action::MoveForward,
        Some((k, _)) if k > 0 => Action::TurnLeft,
        Some(_) => Action::TurnRight,
        // Nothing near the path can be stepped on. Turning toward the aim would alternate
        // left and right around its bearing forever; a steady sweep instead shows the map
        // more of the surroundings, and the stuck watchdog gives the target up after two
        // full circles.
        None => Action::TurnLeft,
    }
}

/// Of the headings whole turns reach, the one nearest `desired_rad` (never more than a right
/// angle off) whose step `usable` accepts, as signed turns from `yaw_rad`; fewer turns win
/// among near-equal headings, so the choice is stable.
fn best_turn(
    p: &ControllerParams,
    yaw_rad: f32,
    desired_rad: f32,
    usable: impl Fn(f32) -> bool,
) -> Option<(i32, f32)> {
    let turns = (std::f32::consts::PI / p.turn_rad).floor() as i32;
    let mut best: Option<(i32, f32)> = None;
    for k in -turns..=turns {
        let heading = yaw_rad + k as f32 * p.turn_rad;
        let err = wrap_angle_rad(heading - desired_rad).abs();
        if err > std::f32::consts::FRAC_PI_2 + 1e-3 || !usable(heading) {
            continue;
        }
        let cost = err + 1e-3 * k.unsigned_abs() as f32;
        if best.is_none_or(|(_, c)| cost < c) {
            best = Some((k, cost));
        }
    }
    best
}

/// Whether every point of a forward step lies on a cell the planner would cross: traversable
/// (free, no obstacle centre within the agent's radius), or free and inside the disk the
/// agent stands in, which the planner always lets it leave.
fn forward_on_planner_cells(
    grid: Option<&OccupancyGrid>,
    p: &ControllerParams,
    xy_m: [f32; 2],
    yaw_rad: f32,
) -> bool {
    let Some(grid) = grid else {
        return false;
    };
    step_points(p, xy_m, yaw_rad).all(|(along, center)| {
        grid.world_to_cell(center).is_some_and(|(ix, iy)| {
            grid.traversable(ix, iy)
                || (along <= p.agent_radius_m && grid.get(ix, iy) == Some(Cell::Free))
        })
    })
}

/// Whether the agent's footprint (a disk of its radius) meets a mapped obstacle, or leaves
/// the map, anywhere along one forward step at `yaw_rad`. Without a map every step is
/// blocked.
pub fn forward_blocked(
    grid: Option<&OccupancyGrid>,
    p: &ControllerParams,
    xy_m: [f32; 2],
    yaw_rad: f32,
) -> bool {
    let Some(grid) = grid else {
        return true;
    };
    let cell_m = grid.cell_m();
    let radius_m = p.agent_radius_m + 0.5 * cell_m;
    let r_cells = (radius_m / cell_m).ceil() as i64;
    for (_, center) in step_points(p, xy_m, yaw_rad) {
        let Some((cx, cy)) = grid.world_to_cell(center) else {
            return true;
        };
        for dy in -r_cells..=r_cells {
            for dx in -r_cells..=r_cells {
                let (x, y) = (cx as i64 + dx, cy as i64 + dy);
                if x < 0 || y < 0 {
                    return true;
                }
                let cell_center = grid.cell_center_m(x as usize, y as usize);
                // Distance from the disk centre to the nearest point of the cell.
                let ex = ((cell_center[0] - center[0]).abs() - 0.5 * cell_m).max(0.0);
                let ey = ((cell_center[1] - center[1]).abs() - 0.5 * cell_m).max(0.0);
                if ex * ex + ey * ey > p.agent_radius_m * p.agent_radius_m {
                    continue;
                }
                match grid.get(x as usize, y as usize) {
                    Some(Cell::Obstacle) | None => return true,
                    _ => {}
                }
            }
        }
    }
    false
}

/// Whether a forward step at `yaw_rad` that [`forward_blocked`] refuses is still allowed
/// because the robot is already inside an obstacle's reach (clearance below its radius) and
/// no point of the step comes nearer to any mapped obstacle than where it stands. Leaving the
/// map is never allowed.
pub fn forward_escapes(
    grid: Option<&OccupancyGrid>,
    p: &ControllerParams,
    xy_m: [f32; 2],
    yaw_rad: f32,
) -> bool {
    let Some(grid) = grid else {
        return false;
    };
    let limit_m = p.agent_radius_m + grid.cell_m();
    let Some(start_m) = clearance_m(grid, xy_m, limit_m) else {
        return false;
    };
    if start_m >= p.agent_radius_m {
        return false;
    }
    step_points(p, xy_m, yaw_rad).all(|(_, center)| {
        clearance_m(grid, center, limit_m).is_some_and(|d| d >= start_m - ESCAPE_SLACK_M)
    })
}

/// The points a forward step at `yaw_rad` is checked at, a third, two thirds and all of the
/// way, each with its distance along the step.
fn step_points(
    p: &ControllerParams,
    xy_m: [f32; 2],
    yaw_rad: f32,
) -> impl Iterator<Item = (f32, [f32; 2])> {
    const SAMPLES: u8 = 3;
    let (s, c) = yaw_rad.sin_cos();
    let step_m = p.forward_step_m;
    (1..=SAMPLES).map(move |i| {
        let along = step_m * f32::from(i) / f32::from(SAMPLES);
        (along, [xy_m[0] + c * along, xy_m[1] + s * along])
    })
}

/// A step may graze this much nearer an obstacle and still count as not approaching it: the
/// distances are to 5 cm cells, and a step along a wall changes them by rounding alone.
const ESCAPE_SLACK_M: f32 = 0.005;

/// Distance from `xy_m` to the nearest point of a mapped obstacle cell, capped at `limit_m`
/// (nothing nearer); `None` when the point or its neighbourhood leaves the map.
fn clearance_m(grid: &OccupancyGrid, xy_m: [f32; 2], limit_m: f32) -> Option<f32> {
    let cell_m = grid.cell_m();
    let (cx, cy) = grid.world_to_cell(xy_m)?;
    let r_cells = (limit_m / cell_m).ceil() as i64 + 1;
    let mut best = limit_m;
    for dy in -r_cells..=r_cells {
        for dx in -r_cells..=r_cells {
            let (x, y) = (cx as i64 + dx, cy as i64 + dy);
            let (Ok(ux), Ok(uy)) = (usize::try_from(x), usize::try_from(y)) else {
                return None;
            };
            match grid.get(ux, uy) {
                None => return None,
                Some(Cell::Obstacle) => {
                    let cell_center = grid.cell_center_m(ux, uy);
                    let ex = ((cell_center[0] - xy_m[0]).abs() - 0.5 * cell_m).max(0.0);
                    let ey = ((cell_center[1] - xy_m[1]).abs() - 0.5 * cell_m).max(0.0);
                    best = best.min((ex * ex + ey * ey).sqrt());
                }
                Some(_) => {}
            }
        }
    }
    Some(best)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mapping::GridSpec;

    fn params() -> ControllerParams {
        ControllerParams {
            forward_step_m: 0.25,
            turn_rad: 30f32.to_radians(),
            lookahead_m: 0.5,
            heading_tolerance_rad: 16f32.to_radians(),
            agent_radius_m: 0.18,
        }
    }

    /// A 10 m free square around the origin, with a wall across x = 1.
    fn grid(wall: bool) -> OccupancyGrid {
        let mut g = OccupancyGrid::with_inflation(
            GridSpec {
                size_cells: 200,
                cell_m: 0.05,
            },
            [0.0, 0.0],
            0.18,
        )
        .unwrap();
        for ix in 0..200 {
            for iy in 0..200 {
                let c = g.cell_center_m(ix, iy);
                if c[0].abs() < 4.0 && c[1].abs() < 4.0 {
                    g.set(ix, iy, Cell::Free);
                }
                if wall && (c[0] - 1.0).abs() < 0.05 {
                    g.mark_obstacle_at(c);
                }
            }
        }
        g
    }

    fn at(x: f32, y: f32, yaw: f32) -> PlanarPose {
        PlanarPose {
            xy_m: [x, y],
            yaw_rad: yaw,
        }
    }

    #[test]
    fn steps_along_the_path_and_turns_toward_it() {
        let g = grid(false);
        let path = [[0.0, 0.0], [1.0, 0.0], [2.0, 0.0]];
        let f = |pose| follow(Some(&g), &params(), pose, &path, None, 0.2);
        assert_eq!(f(at(0.0, 0.0, 0.0)), Action::MoveForward);
        assert_eq!(
            f(at(0.0, 0.0, 0.2)),
            Action::MoveForward,
            "within tolerance"
        );
        assert_eq!(f(at(0.0, 0.0, 1.2)), Action::TurnRight);
        assert_eq!(f(at(0.0, 0.0, -1.2)), Action::TurnLeft);
    }

    #[test]
    fn never_steps_into_a_mapped_obstacle() {
        let g = grid(true);
        let p = params();
        // 0.7 m from the wall's face: a step is clear; 0.3 m: the disk would touch it.
        assert!(!forward_blocked(Some(&g), &p, [0.25, 0.0], 0.0));
        assert!(forward_blocked(Some(&g), &p, [0.6, 0.0], 0.0));
        assert!(!forward_blocked(
            Some(&g),
            &p,
            [0.6, 0.0],
            std::f32::consts::FRAC_PI_2
        ));
        assert!(forward_blocked(None, &p, [0.0, 0.0], 0.0));
        // The path runs through the wall: the agent turns instead of stepping into it.
        let path = [[0.6, 0.0], [2.0, 0.0]];
        let a = follow(Some(&g), &p, at(0.6, 0.0, 0.0), &path, None, 0.2);
        assert_ne!(a, Action::MoveForward);
    }

    #[test]
    fn leaves_an_obstacle_it_stands_too_close_to() {
        // A wall across x = 1; the robot stands 0.1 m from its face, closer than its radius.
        let g = grid(true);
        let p = params();
        let xy = [0.85, 0.0];
        let along = std::f32::consts::FRAC_PI_2;
        assert!(
            forward_blocked(Some(&g), &p, xy, along),
            "the disk touches the wall"
        );
        assert!(
            forward_escapes(Some(&g), &p, xy, along),
            "along the wall, no nearer"
        );
        assert!(
            !forward_blocked(Some(&g), &p, xy, std::f32::consts::PI),
            "backing away"
        );
        assert!(!forward_escapes(Some(&g), &p, xy, 0.0), "into the wall");
        assert!(
            !forward_escapes(Some(&g), &p, xy, 0.6),
            "slanting toward it"
        );
        // Far from the wall nothing needs escaping: the disk test alone decides.
        assert!(!forward_escapes(Some(&g), &p, [0.0, 0.0], 0.0));
        // The path runs along the wall: the robot steps instead of turning on the spot.
        let path = [xy, [0.85, 2.0]];
        let a = follow(Some(&g), &p, at(0.85, 0.0, along), &path, None, 0.2);
        assert_eq!(a, Action::MoveForward);
    }

    #[test]
    fn boxed_in_it_sweeps_one_way_instead_of_alternating() {
        // A ring of obstacles 0.2-0.25 m around the robot: no step in any direction passes
        // either test, so the only useful thing is to keep turning one way.
        let mut g = grid(false);
        for ix in 0..200 {
            for iy in 0..200 {
                let c = g.cell_center_m(ix, iy);
                let r = (c[0] * c[0] + c[1] * c[1]).sqrt();
                if (0.2..=0.25).contains(&r) {
                    g.mark_obstacle_at(c);
                }
            }
        }
        let p = params();
        let path = [[0.0, 0.0], [2.0, 0.0]];
        for yaw in [0.1, -0.1] {
            let a = follow(Some(&g), &p, at(0.0, 0.0, yaw), &path, None, 0.2);
            assert_eq!(a, Action::TurnLeft, "yaw {yaw}: the same way on both sides");
        }
        assert!(!forward_on_planner_cells(Some(&g), &p, [0.0, 0.0], 0.0));
        assert!(forward_on_planner_cells(
            Some(&grid(false)),
            &p,
            [0.0, 0.0],
            0.0
        ));
    }

    #[test]
    fn at_the_end_it_faces_the_target() {
        let g = grid(false);
        let path = [[0.0, 0.0], [0.05, 0.0]];
        let p = params();
        let face_left = follow(
            Some(&g),
            &p,
            at(0.0, 0.0, 0.0),
            &path,
            Some([0.0, 1.0]),
            0.08,
        );
        assert_eq!(face_left, Action::TurnLeft);
        let face_right = follow(
            Some(&g),
            &p,
            at(0.0, 0.0, 0.0),
            &path,
            Some([0.0, -1.0]),
            0.08,
        );
        assert_eq!(face_right, Action::TurnRight);
        assert_eq!(
            follow(Some(&g), &p, at(0.0, 0.0, 0.0), &[], None, 0.2),
            Action::TurnLeft
        );
    }
}
