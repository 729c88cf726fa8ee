//! One ObjectNav episode played against the service through the public API: render, detect,
//! send the frame, execute the returned action, and score the outcome against the ground
//! truth (which the service never sees).

use super::agent::Agent;
use super::client::{
    Answer, DetectionPayload, EpisodeChannel, FramePayload, NavClient, SessionParams,
};
use super::detector::{DetectionKind, DetectorConfig, NoisyDetector, add_depth_noise};
use super::episode::{Episode, HouseEnv};
use super::metrics::{EpisodeResult, RejectionRecord, soft_spl, spl};
use crate::camera::Intrinsics;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use sgnav_client::codec::{encode_f32_m, encode_rle};
use sgnav_client::wire::SceneGraph;
use std::collections::BTreeSet;
use std::path::PathBuf;
use std::sync::Arc;

pub struct EpisodeSettings {
    pub reasoner: String,
    pub sync_llm: bool,
    pub save_maps: Option<String>,
    pub out: Option<PathBuf>,
    pub width: u32,
    pub height: u32,
    pub hfov_deg: f64,
    pub max_steps: u32,
    pub success_m: f64,
    pub detector: DetectorConfig,
    pub depth_noise: f32,
    /// A robot on a clock: each frame is sent no sooner than this long after the previous
    /// one was sent (a late answer sends the next frame at once). `None`: as fast as the
    /// service answers, which is what the evaluation does.
    pub frame_period: Option<std::time::Duration>,
}

impl EpisodeSettings {
    fn intrinsics(&self) -> Intrinsics {
        Intrinsics::from_hfov(self.width, self.height, self.hfov_deg.to_radians() as f32)
    }
}

/// What the detector reported of one frame, by ground truth.
struct FrameTruth {
    /// `(object id, kind)` of every detection carrying the goal label.
    goal_labelled: Vec<(u32, DetectionKind)>,
}

/// Ground truth gathered over an episode, for scoring what the service did with it.
#[derive(Debug, Default)]
pub struct Sightings {
    /// First step at which a real goal instance was reported with the goal label.
    pub goal_seen_step: Option<u32>,
    /// Objects reported with the goal label at least once (real or not).
    pub goal_labelled: BTreeSet<u32>,
}

impl Sightings {
    fn record(&mut self, step: u32, truth: &FrameTruth) {
        for &(id, kind) in &truth.goal_labelled {
            self.goal_labelled.insert(id);
            if kind == DetectionKind::Correct && self.goal_seen_step.is_none() {
                self.goal_seen_step = Some(step);
            }
        }
    }

    /// Whether the object nearest `xy`, among those reported with the goal label, is a real
    /// goal instance; `None` when nothing was reported with the goal label.
    pub fn nearest_is_real(&self, env: &HouseEnv, goal: &str, xy: [f64; 2]) -> Option<bool> {
        env.house
            .objects
            .iter()
            .filter(|o| self.goal_labelled.contains(&o.id))
            .map(|o| (o.as_box().footprint_distance_m(xy), o.category == goal))
            .min_by(|a, b| a.0.total_cmp(&b.0))
            .map(|(_, real)| real)
    }
}

fn render_frame(
    env: &HouseEnv,
    agent: Agent,
    seq: u64,
    det: &mut NoisyDetector,
    rng: &mut ChaCha8Rng,
    sim: &EpisodeSettings,
    goal: &str,
) -> (FramePayload, FrameTruth) {
    let k = sim.intrinsics();
    let pose = agent.pose();
    let mut view = env.renderer.render(&pose, &k);
    let found = det.detect(&view, &env.house, goal, seq);
    let truth = FrameTruth {
        goal_labelled: found
            .iter()
            .filter(|d| d.label == goal)
            .map(|d| (d.object_id, d.kind))
            .collect(),
    };
    let detections = found
        .into_iter()
        .map(|d| DetectionPayload {
            mask: encode_rle(&d.mask_rowmajor, view.height, view.width),
            label: d.label,
            score: d.score,
            bbox: d.bbox,
        })
        .collect();
    add_depth_noise(&mut view.depth_m, sim.depth_noise, rng);
    let p = pose.position();
    let frame = FramePayload {
        seq,
        position: [f64::from(p.x), f64::from(p.y), f64::from(p.z)],
        orientation_xyzw: pose.orientation_xyzw().map(f64::from),
        depth_f32_le: encode_f32_m(&view.depth_m),
        detections,
    };
    (frame, truth)
}

/// Everything an episode did, before it is scored.
pub struct Outcome {
    pub agent: Agent,
    pub steps: u32,
    pub path_m: f64,
    pub stop_called: bool,
    pub collisions: u32,
    pub service_errors: u32,
    pub end_reason: String,
    pub trajectory: Vec<[f64; 2]>,
    pub last: Option<Answer>,
    pub hits: Vec<String>,
    /// `[map, plan, total]` milliseconds the service reported, per frame.
    pub service_ms: Vec<[f64; 3]>,
    pub traffic: Option<super::client::ReasonerTraffic>,
    pub sightings: Sightings,
    pub rejections: Vec<RejectionRecord>,
}

impl Outcome {
    /// At the episode's start pose, nothing done yet.
    pub fn start(ep: &Episode, max_steps: u32) -> Self {
        Self {
            agent: Agent {
                xy: ep.start_xy_m,
                yaw: ep.start_yaw_rad,
            },
            steps: 0,
            path_m: 0.0,
            stop_called: false,
            collisions: 0,
            service_errors: 0,
            end_reason: format!("step budget of {max_steps} used"),
            trajectory: vec![ep.start_xy_m],
            last: None,
            hits: Vec::new(),
            service_ms: Vec::new(),
            traffic: None,
            sightings: Sightings::default(),
            rejections: Vec::new(),
        }
    }
}

/// One line of an episode's decision trace (`traces/*.jsonl` of `--save-maps`): the pose
/// the frame was taken at and what the service answered, with no wall time, so that a seed
/// reproduces it byte for byte.
fn trace_line(step: u32, agent: Agent, a: &Answer) -> String {
    let rejections: Vec<serde_json::Value> = a
        .rejections
        .iter()
        .map(|r| {
            serde_json::json!({
                "label": r.label, "position_m": r.position, "cause": r.cause, "reason": r.reason,
            })
        })
        .collect();
    let line = serde_json::json!({
        "step": step,
        "xy_m": agent.xy,
        "yaw_rad": agent.yaw,
        "action": a.action,
        "mode": a.mode,
        "target_kind": a.target_kind,
        "target_position_m": a.target_position,
        "summary": a.summary,
        "rejections": rejections,
    });
    format!("{line}\n")
}

/// Writes `dir/sub/name`, an extra of `--save-maps`: one that cannot be written costs only
/// itself, not the episode or the run, and is reported on stderr.
fn save_extra(dir: &std::path::Path, sub: &str, name: &str, bytes: &[u8]) {
    let path = dir.join(sub).join(name);
    if let Err(e) =
        std::fs::create_dir_all(dir.join(sub)).and_then(|()| std::fs::write(&path, bytes))
    {
        eprintln!("sgnav sim: could not write {}: {e}", path.display());
    }
}

/// Scores an outcome against the ground truth.
pub fn finish(
    env: &HouseEnv,
    ep: &Episode,
    policy: &str,
    sim: &EpisodeSettings,
    o: Outcome,
) -> EpisodeResult {
    let final_distance_m = env
        .distance_to_category_m(&ep.goal, o.agent.xy)
        .unwrap_or(f64::INFINITY);
    let success = o.stop_called && env.is_success(&ep.goal, o.agent.xy);
    let final_geodesic_m = env
        .geodesic_to_success_m(&ep.goal, o.agent.xy)
        .unwrap_or(ep.optimal_m);
    let at_object = o
        .last
        .as_ref()
        .filter(|a| a.target_kind == "object")
        .map(|a| {
            a.target_position
                .and_then(|p| o.sightings.nearest_is_real(env, &ep.goal, p))
                .unwrap_or(false)
        });
    let failed_object_stop = o.stop_called && !success;
    EpisodeResult {
        episode: ep.clone(),
        policy: policy.to_string(),
        success,
        success_straight_line: o.stop_called && final_distance_m <= sim.success_m,
        spl: spl(success, ep.optimal_m, o.path_m),
        soft_spl: soft_spl(ep.optimal_m, final_geodesic_m, ep.optimal_m, o.path_m),
        steps: o.steps,
        path_length_m: o.path_m,
        final_geodesic_m,
        final_distance_m,
        stop_called: o.stop_called,
        false_positive_stop: failed_object_stop && at_object == Some(false),
        unreached_goal_stop: failed_object_stop && at_object == Some(true),
        goal_seen_step: o.sightings.goal_seen_step,
        // Verification that turned a real goal down; giving up on an unreachable one is a
        // planning failure, not a re-perception one.
        true_goal_rejected: o
            .rejections
            .iter()
            .any(|r| r.real_goal && r.cause == "verification"),
        rejections: o.rejections,
        collisions: o.collisions,
        collided_with: o.hits,
        service_ms: o.service_ms,
        service_errors: o.service_errors,
        end_reason: o.end_reason,
        trajectory: o.trajectory,
        reasoner_traffic: o.traffic,
    }
}

pub async fn run_episode(
    client: &NavClient,
    env: Arc<HouseEnv>,
    ep: Episode,
    policy: &str,
    sim: &Arc<EpisodeSettings>,
) -> anyhow::Result<EpisodeResult> {
    run_episode_with(client, env, ep, policy, sim, false)
        .await
        .map(|(r, _)| r)
}

/// Plays one episode; with `want_graph`, also returns the service's final scene graph.
pub(crate) async fn run_episode_with(
    client: &NavClient,
    env: Arc<HouseEnv>,
    ep: Episode,
    policy: &str,
    sim: &Arc<EpisodeSettings>,
    want_graph: bool,
) -> anyhow::Result<(EpisodeResult, Option<SceneGraph>)> {
    let id = client
        .create_session(&SessionParams {
            goal: &ep.goal,
            width: sim.width,
            height: sim.height,
            hfov_deg: sim.hfov_deg,
            policy,
            seed: ep.seed,
            max_steps: sim.max_steps,
            success_distance_m: sim.success_m,
            reasoner: &sim.reasoner,
            sync_llm: sim.sync_llm,
        })
        .await?;
    let mut channel: EpisodeChannel = client.channel(&id).await?;
    let mut o = Outcome::start(&ep, sim.max_steps);
    let mut detector = NoisyDetector::new(sim.detector.clone(), ep.seed)?;
    let mut rng = ChaCha8Rng::seed_from_u64(ep.seed ^ 0x005e_ed0f_de97);
    let mut next_send = tokio::time::Instant::now();
    let mut trace = sim
        .save_maps
        .as_deref()
        .filter(|prefix| ep.id.starts_with(prefix))
        .map(|_| Vec::new());
    for seq in 1..=u64::from(sim.max_steps) {
        let (e, s, agent, goal) = (env.clone(), sim.clone(), o.agent, ep.goal.clone());
        let (frame, truth, d, r) = tokio::task::spawn_blocking(move || {
            let (f, t) = render_frame(&e, agent, seq, &mut detector, &mut rng, &s, &goal);
            (f, t, detector, rng)
        })
        .await?;
        detector = d;
        rng = r;
        let step = seq as u32;
        o.sightings.record(step, &truth);
        if let Some(period) = sim.frame_period {
            tokio::time::sleep_until(next_send).await;
            next_send = tokio::time::Instant::now().max(next_send + period);
        }
        let answer = match channel.submit(frame).await {
            Ok(a) => a,
            Err(e) => {
                o.service_errors += 1;
                o.end_reason = format!("service error: {e}");
                break;
            }
        };
        o.steps += 1;
        o.service_ms
            .push([answer.map_ms, answer.plan_ms, answer.total_ms]);
        for r in &answer.rejections {
            o.rejections.push(RejectionRecord {
                step,
                reason: r.reason.clone(),
                cause: r.cause.clone(),
                real_goal: o
                    .sightings
                    .nearest_is_real(&env, &ep.goal, r.position)
                    .unwrap_or(false),
            });
        }
        if let Some(lines) = &mut trace {
            lines.push(trace_line(step, o.agent, &answer));
        }
        if answer.action == "stop" {
            o.stop_called = true;
            o.end_reason = answer.summary.clone();
            o.last = Some(answer);
            break;
        }
        if let Some(hit) = o.agent.apply_hit(&answer.action, &env, &mut o.path_m) {
            o.collisions += 1;
            o.hits.push(hit);
        }
        o.trajectory.push(o.agent.xy);
        o.last = Some(answer);
    }
    drop(channel);
    if let Some(prefix) = &sim.save_maps
        && ep.id.starts_with(prefix.as_str())
        && let Some(dir) = &sim.out
    {
        // A map that cannot be fetched only costs the picture, not the episode.
        if let Ok(png) = client.map_png(&id).await {
            save_extra(
                dir,
                "service_maps",
                &format!("{policy}_{}.png", ep.id),
                &png,
            );
        }
        if let Some(lines) = &trace {
            let name = format!("{policy}_{}.jsonl", ep.id);
            save_extra(dir, "traces", &name, lines.concat().as_bytes());
        }
    }
    let graph = if want_graph {
        Some(client.graph(&id).await?)
    } else {
        None
    };
    if sim.reasoner == "llm" {
        o.traffic = Some(client.reasoner_traffic(&id).await?);
    }
    client.delete_session(&id).await;
    Ok((finish(&env, &ep, policy, sim, o), graph))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::client::Answer;
    use crate::scene::{House, Room, SceneObject, Wall};

    /// A 6 x 4 m room with a bed at its east end, and a bathroom behind its north wall
    /// with a toilet against that wall.
    fn one_room() -> HouseEnv {
        let corners = [[0.0, 0.0], [6.0, 0.0], [6.0, 4.0], [0.0, 4.0]];
        let mut walls: Vec<Wall> = (0..4)
            .map(|i| Wall {
                from_m: corners[i],
                to_m: corners[(i + 1) % 4],
                height_m: 2.5,
                thickness_m: 0.1,
                doors: Vec::new(),
            })
            .collect();
        for (a, b) in [
            ([0.0, 4.0], [0.0, 6.0]),
            ([0.0, 6.0], [6.0, 6.0]),
            ([6.0, 6.0], [6.0, 4.0]),
        ] {
            walls.push(Wall {
                from_m: a,
                to_m: b,
                height_m: 2.5,
                thickness_m: 0.1,
                doors: Vec::new(),
            });
        }
        let house = House {
            id: "scripted".to_string(),
            rooms: vec![
                Room {
                    id: "r0".to_string(),
                    room_type: "bedroom".to_string(),
                    floor_polygon_m: corners.to_vec(),
                },
                Room {
                    id: "r1".to_string(),
                    room_type: "bathroom".to_string(),
                    floor_polygon_m: vec![[0.0, 4.0], [6.0, 4.0], [6.0, 6.0], [0.0, 6.0]],
                },
            ],
            walls,
            objects: vec![
                SceneObject {
                    id: 1,
                    category: "bed".to_string(),
                    center_m: [5.0, 2.0, 0.3],
                    half_extents_m: [0.9, 0.8, 0.3],
                    yaw_rad: 0.0,
                },
                SceneObject {
                    id: 2,
                    category: "toilet".to_string(),
                    center_m: [1.0, 4.35, 0.4],
                    half_extents_m: [0.2, 0.3, 0.4],
                    yaw_rad: 0.0,
                },
            ],
        };
        HouseEnv::new(house, 1.0).unwrap()
    }

    fn settings() -> EpisodeSettings {
        EpisodeSettings {
            reasoner: "embedded".to_string(),
            sync_llm: false,
            save_maps: None,
            out: None,
            width: 16,
            height: 12,
            hfov_deg: 79.0,
            max_steps: 500,
            success_m: 1.0,
            detector: DetectorConfig::default(),
            depth_noise: 0.0,
            frame_period: None,
        }
    }

    fn episode(env: &HouseEnv, goal: &str, start: [f64; 2]) -> Episode {
        Episode {
            id: "scripted-00".into(),
            house_id: "scripted".into(),
            goal: goal.into(),
            start_xy_m: start,
            start_yaw_rad: 0.0,
            optimal_m: env.geodesic_to_success_m(goal, start).unwrap_or(0.0),
            seed: 1,
        }
    }

    fn stop_answer(target: [f64; 2]) -> Answer {
        Answer {
            action: "stop".into(),
            mode: "done".into(),
            target_kind: "object".into(),
            target_position: Some(target),
            summary: String::new(),
            rejections: Vec::new(),
            map_ms: 0.0,
            plan_ms: 0.0,
            total_ms: 0.0,
        }
    }

    #[test]
    fn scripted_episode_success_and_spl_by_hand() {
        let env = one_room();
        let sim = settings();
        // Start at (1, 2) facing +x. The bed's footprint starts at x = 4.1, so the success
        // region starts at x = 3.1: the optimum is 2.1 m (within a cell of it on the grid).
        let ep = episode(&env, "bed", [1.0, 2.0]);
        assert!(
            (ep.optimal_m - 2.1).abs() < 0.08,
            "optimal {}",
            ep.optimal_m
        );
        // A detour: turn left, one step, turn back right, then ten steps straight east.
        let script = [
            "turn_left",
            "turn_left",
            "turn_left",
            "move_forward",
            "turn_right",
            "turn_right",
            "turn_right",
        ];
        let mut o = Outcome::start(&ep, 500);
        for a in script
            .iter()
            .chain(std::iter::repeat_n(&"move_forward", 10))
        {
            assert!(!o.agent.apply(a, &env, &mut o.path_m), "{a} collided");
            o.steps += 1;
        }
        o.stop_called = true;
        o.steps += 1;
        o.sightings.goal_labelled.insert(1);
        o.last = Some(stop_answer([5.0, 2.0]));
        // 11 steps of 0.25 m: 2.75 m walked; now at x = 3.5, y = 2.25, 0.6 m from the bed.
        assert!((o.path_m - 2.75).abs() < 1e-9);
        assert!((o.agent.xy[0] - 3.5).abs() < 1e-6 && (o.agent.xy[1] - 2.25).abs() < 1e-6);
        let r = finish(&env, &ep, "scripted", &sim, o);
        assert!(r.success && r.success_straight_line);
        assert!((r.final_distance_m - 0.6).abs() < 1e-6);
        assert!((r.spl - ep.optimal_m / 2.75).abs() < 1e-9, "spl {}", r.spl);
        assert_eq!(r.final_geodesic_m, 0.0);
        assert!((r.soft_spl - ep.optimal_m / 2.75).abs() < 1e-9);
        assert!(!r.false_positive_stop && !r.unreached_goal_stop);
    }

    #[test]
    fn stopping_short_is_a_failure_with_partial_soft_spl() {
        let env = one_room();
        let sim = settings();
        let ep = episode(&env, "bed", [1.0, 2.0]);
        let mut o = Outcome::start(&ep, 500);
        o.stop_called = true;
        // The service believed the toilet was the bed (its detector said so).
        o.sightings.goal_labelled.extend([1, 2]);
        o.last = Some(stop_answer([1.0, 4.3]));
        for _ in 0..4 {
            o.agent.apply("move_forward", &env, &mut o.path_m);
        }
        let r = finish(&env, &ep, "scripted", &sim, o);
        // At x = 2: 2.1 m from the bed, 1.1 m of geodesic left; stopped at a false goal.
        assert!(!r.success);
        assert_eq!(r.spl, 0.0);
        assert!((r.final_geodesic_m - (ep.optimal_m - 1.0)).abs() < 0.08);
        let expected =
            (1.0 - r.final_geodesic_m / ep.optimal_m) * (ep.optimal_m / ep.optimal_m.max(1.0));
        assert!((r.soft_spl - expected).abs() < 1e-9);
        assert!(r.false_positive_stop && !r.unreached_goal_stop);
    }

    #[test]
    fn a_stop_behind_a_wall_is_not_a_success() {
        let env = one_room();
        let sim = settings();
        // Right below the toilet, 0.45 m away in a straight line, but the wall is between.
        let xy = [1.0, 3.7];
        assert!(env.distance_to_category_m("toilet", xy).unwrap() < 0.5);
        assert!(!env.is_success("toilet", xy));
        // In the (doorless) bathroom, in front of the toilet, it counts.
        assert!(env.is_success("toilet", [1.0, 5.3]));
        assert!(
            env.geodesic_to_success_m("toilet", xy).is_none(),
            "no way in"
        );
        let ep = Episode {
            optimal_m: 3.0,
            ..episode(&env, "toilet", xy)
        };
        let mut o = Outcome::start(&ep, 500);
        o.stop_called = true;
        o.sightings.goal_labelled.insert(2);
        o.last = Some(stop_answer([1.0, 4.35]));
        let r = finish(&env, &ep, "scripted", &sim, o);
        assert!(!r.success, "success through a wall");
        assert!(
            r.success_straight_line,
            "the old rule would have counted it"
        );
        assert!(r.unreached_goal_stop && !r.false_positive_stop);
    }

    #[test]
    fn nearest_reported_object_decides_whether_a_candidate_was_real() {
        let env = one_room();
        let mut s = Sightings::default();
        assert_eq!(s.nearest_is_real(&env, "bed", [5.0, 2.0]), None);
        s.record(
            3,
            &FrameTruth {
                goal_labelled: vec![(2, DetectionKind::LookAlike)],
            },
        );
        assert_eq!(s.goal_seen_step, None, "a look-alike is not the goal");
        s.record(
            7,
            &FrameTruth {
                goal_labelled: vec![(1, DetectionKind::Correct)],
            },
        );
        assert_eq!(s.goal_seen_step, Some(7));
        assert_eq!(s.nearest_is_real(&env, "bed", [4.8, 2.1]), Some(true));
        assert_eq!(s.nearest_is_real(&env, "bed", [1.1, 4.2]), Some(false));
    }
}
