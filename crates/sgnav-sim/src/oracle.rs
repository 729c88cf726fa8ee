//! The `oracle` policy (sim-only): it knows where the goal is, descends the simulator's own
//! ground-truth geodesic field with the same discrete actions as the service (0.25 m steps,
//! 30° turns), and stops just inside the success distance. It bounds what planning alone can reach under this
//! action model and success rule.

use super::agent::{Agent, STEP_M, TURN_RAD};
use super::episode::{Episode, HouseEnv, ORACLE_STOP_MARGIN_M};
use super::geodesic::GeodesicField;
use super::metrics::EpisodeResult;
use super::play::{EpisodeSettings, Outcome, finish};
use crate::camera::wrap_angle_rad;

pub const ORACLE: &str = "oracle";

/// How far along the ground-truth path the oracle aims.
const AIM_AHEAD_M: f64 = 0.4;
/// Heading error within which it steps forward instead of turning.
const HEADING_TOLERANCE_RAD: f64 = 16.0 * std::f64::consts::PI / 180.0;

/// The next action: among the twelve headings reachable by whole turns, the one whose
/// free forward step ends nearest the goal by the ground-truth field (fewer turns on ties);
/// forward when that is the current heading, else a turn toward it. `None` when no free
/// step gets any nearer (a local minimum of the discretised field).
fn greedy_action(env: &HouseEnv, field: &GeodesicField, agent: Agent) -> Option<&'static str> {
    let here = distance_at(env, field, agent.xy)?;
    let mut best: Option<(i32, f64)> = None;
    for k in -5i32..=6 {
        let yaw = agent.yaw + f64::from(k) * TURN_RAD;
        if !agent.step_clear(env, yaw) {
            continue;
        }
        let (s, c) = yaw.sin_cos();
        let end = [agent.xy[0] + STEP_M * c, agent.xy[1] + STEP_M * s];
        let Some(d) = distance_at(env, field, end) else {
            continue;
        };
        let cost = d + 1e-4 * f64::from(k.unsigned_abs());
        if d < here - 1e-3 && best.is_none_or(|(_, b)| cost < b) {
            best = Some((k, cost));
        }
    }
    best.map(|(k, _)| match k {
        0 => "move_forward",
        k if k > 0 => "turn_left",
        _ => "turn_right",
    })
}

fn distance_at(env: &HouseEnv, field: &GeodesicField, xy: [f64; 2]) -> Option<f64> {
    let (ix, iy) = env.grid.world_to_cell(xy)?;
    field.distance_m(ix, iy)
}

/// Last resort when no search gets nearer: the whole-turn heading closest to the direction
/// of the path a little ahead whose step is free.
fn aim_action(env: &HouseEnv, agent: Agent, desired: f64) -> &'static str {
    let err_of = |yaw: f64| f64::from(wrap_angle_rad((yaw - desired) as f32)).abs();
    if err_of(agent.yaw) <= HEADING_TOLERANCE_RAD && agent.step_clear(env, agent.yaw) {
        return "move_forward";
    }
    let mut best: Option<(i32, f64)> = None;
    for k in -6i32..=6 {
        let yaw = agent.yaw + f64::from(k) * TURN_RAD;
        let err = err_of(yaw);
        if err > std::f64::consts::FRAC_PI_2 + 1e-6 || !agent.step_clear(env, yaw) {
            continue;
        }
        let cost = err + 1e-3 * f64::from(k.unsigned_abs());
        if best.is_none_or(|(_, c)| cost < c) {
            best = Some((k, cost));
        }
    }
    match best {
        Some((0, _)) => "move_forward",
        Some((k, _)) if k > 0 => "turn_left",
        Some(_) => "turn_right",
        None => "turn_left",
    }
}

/// Free forward steps searched at once when no single step gets nearer.
const SEARCH_DEPTH: usize = 3;

/// At a local minimum: the sequence of up to [`SEARCH_DEPTH`] free forward steps (each along
/// one of the twelve whole-turn headings) that ends nearest the goal, if it ends nearer
/// than `agent` is now. Returns the absolute headings of its steps.
fn search_steps(env: &HouseEnv, field: &GeodesicField, agent: Agent) -> Option<Vec<f64>> {
    let here = distance_at(env, field, agent.xy)?;
    let mut best: Option<(f64, Vec<f64>)> = None;
    let mut frontier: Vec<(Agent, Vec<f64>)> = vec![(agent, Vec::new())];
    for _ in 0..SEARCH_DEPTH {
        let mut next = Vec::new();
        for (a, headings) in &frontier {
            for k in -5i32..=6 {
                let yaw = agent.yaw + f64::from(k) * TURN_RAD;
                if !a.step_clear(env, yaw) {
                    continue;
                }
                let (s, c) = yaw.sin_cos();
                let moved = Agent {
                    xy: [a.xy[0] + STEP_M * c, a.xy[1] + STEP_M * s],
                    yaw,
                };
                let Some(d) = distance_at(env, field, moved.xy) else {
                    continue;
                };
                let mut seq = headings.clone();
                seq.push(yaw);
                if d < here - 1e-3 && best.as_ref().is_none_or(|(b, _)| d < *b - 1e-9) {
                    best = Some((d, seq.clone()));
                }
                next.push((moved, seq));
            }
        }
        if best.is_some() {
            break;
        }
        frontier = next;
    }
    best.map(|(_, seq)| seq)
}

/// The action that turns toward absolute heading `yaw`, or steps when already on it.
fn toward(agent: Agent, yaw: f64) -> &'static str {
    let err = f64::from(wrap_angle_rad((yaw - agent.yaw) as f32));
    if err.abs() < 1e-3 {
        "move_forward"
    } else if err > 0.0 {
        "turn_left"
    } else {
        "turn_right"
    }
}

/// Plays one episode as the oracle.
pub fn run_oracle(env: &HouseEnv, ep: &Episode, sim: &EpisodeSettings) -> EpisodeResult {
    let mut o = Outcome::start(ep, sim.max_steps);
    let Some(field) = env.oracle_field(&ep.goal) else {
        o.end_reason = "oracle: goal unreachable".to_string();
        return finish(env, ep, ORACLE, sim, o);
    };
    // Headings of a multi-step escape from a local minimum, executed before re-planning.
    let mut plan: std::collections::VecDeque<f64> = Default::default();
    while o.steps < sim.max_steps {
        if env
            .goal_distance_m(&ep.goal, o.agent.xy)
            .is_some_and(|d| d <= sim.success_m - ORACLE_STOP_MARGIN_M)
        {
            o.stop_called = true;
            o.steps += 1;
            o.end_reason = "oracle: at the goal".to_string();
            break;
        }
        if distance_at(env, field, o.agent.xy).is_none() {
            o.end_reason = "oracle: goal unreachable".to_string();
            break;
        }
        if plan.is_empty()
            && greedy_action(env, field, o.agent).is_none()
            && let Some(seq) = search_steps(env, field, o.agent)
        {
            plan.extend(seq);
        }
        let action = match plan.front() {
            Some(&yaw) => toward(o.agent, yaw),
            None => greedy_action(env, field, o.agent)
                .unwrap_or_else(|| aim_action(env, o.agent, aim_heading(env, field, o.agent.xy))),
        };
        if action == "move_forward" {
            plan.pop_front();
        }
        o.steps += 1;
        if o.agent.apply(action, env, &mut o.path_m) {
            o.collisions += 1;
            plan.clear();
        }
        o.trajectory.push(o.agent.xy);
    }
    finish(env, ep, ORACLE, sim, o)
}

/// Direction from `xy` to the shortest path's cell [`AIM_AHEAD_M`] ahead.
fn aim_heading(env: &HouseEnv, field: &GeodesicField, xy: [f64; 2]) -> f64 {
    let Some(mut cell) = env.grid.world_to_cell(xy) else {
        return 0.0;
    };
    let mut aim = env.grid.cell_center(cell.0, cell.1);
    for _ in 0..64 {
        let Some(next) = field.next_cell(cell.0, cell.1) else {
            break;
        };
        cell = next;
        aim = env.grid.cell_center(cell.0, cell.1);
        if (aim[0] - xy[0]).hypot(aim[1] - xy[1]) >= AIM_AHEAD_M {
            break;
        }
    }
    (aim[1] - xy[1]).atan2(aim[0] - xy[0])
}
