//! Run outputs: `results.json` (configuration, aggregates, per-episode results; no wall
//! times, so the same seed reproduces it byte for byte), `summary.md`, `timing.json`, and
//! SVG plots (per-category SR bars, top-down maps of a few episodes).

use super::detector::DetectorConfig;
use super::episode::{Episode, HouseEnv, SUCCESS_RULE};
use super::metrics::{Aggregate, EpisodeResult, RejectionRecord, aggregate};
use super::runner::RunConfig;
use serde::Serialize;
use std::fmt::Write as _;
use std::path::Path;
use std::sync::Arc;

#[derive(Serialize)]
struct EpisodeRow<'a> {
    #[serde(flatten)]
    episode: &'a Episode,
    policy: &'a str,
    success: bool,
    success_straight_line: bool,
    spl: f64,
    soft_spl: f64,
    steps: u32,
    path_length_m: f64,
    final_distance_m: f64,
    final_geodesic_m: f64,
    stop_called: bool,
    false_positive_stop: bool,
    unreached_goal_stop: bool,
    goal_seen_step: Option<u32>,
    true_goal_rejected: bool,
    rejections: &'a [RejectionRecord],
    collisions: u32,
    collided_with: &'a [String],
    service_errors: u32,
    end_reason: &'a str,
    #[serde(skip_serializing_if = "Option::is_none")]
    reasoner_traffic: Option<&'a super::client::ReasonerTraffic>,
}

#[derive(Serialize)]
struct Results<'a> {
    config: &'a RunConfig,
    aggregates: &'a [Aggregate],
    episodes: Vec<EpisodeRow<'a>>,
}

fn round4(x: f64) -> f64 {
    (x * 1e4).round() / 1e4
}

pub fn aggregates(config: &RunConfig, results: &[EpisodeResult]) -> Vec<Aggregate> {
    config
        .policies
        .iter()
        .map(|p| {
            let rs: Vec<&EpisodeResult> = results.iter().filter(|r| &r.policy == p).collect();
            aggregate(p, &rs)
        })
        .collect()
}

pub fn markdown(config: &RunConfig, aggs: &[Aggregate], wall_s: f64) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "## sgnav sim: {:?} suite, {} houses, {}x{} camera, seed {}\n",
        config.suite,
        config.houses.len(),
        config.width,
        config.height,
        config.seed
    );
    let _ = writeln!(
        s,
        "| policy | episodes | SR | SPL | SoftSPL | SR (straight line) | FP stops | true goals rejected | steps to goal seen | SR given seen | steps | final dist (m) | collisions | errors |"
    );
    let _ = writeln!(
        s,
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"
    );
    for a in aggs {
        let _ = writeln!(
            s,
            "| {} | {} | {:.3} | {:.3} | {:.3} | {:.3} | {} | {} | {} | {} | {:.0} | {:.2} | {} | {} |",
            a.policy,
            a.episodes,
            a.sr,
            a.spl,
            a.soft_spl,
            a.sr_straight_line,
            a.false_positive_stops,
            a.true_goals_rejected,
            if a.goal_seen_episodes == 0 {
                "-".to_string()
            } else {
                format!(
                    "{:.0} ({} seen)",
                    a.mean_steps_to_goal_seen, a.goal_seen_episodes
                )
            },
            if a.goal_seen_episodes == 0 {
                "-".to_string()
            } else {
                format!("{:.3}", a.sr_given_seen)
            },
            a.mean_steps,
            a.mean_final_distance_m,
            a.collisions,
            a.service_errors
        );
    }
    let _ = writeln!(
        s,
        "\nSuccess: {SUCCESS_RULE}. SR (straight line) applies the old rule (top-down distance to the footprint, walls ignored) to the same stops."
    );
    let mut cats: Vec<&String> = aggs.iter().flat_map(|a| a.per_category.keys()).collect();
    cats.sort();
    cats.dedup();
    let _ = writeln!(s, "\nPer-category SR (successes/episodes):\n");
    let _ = writeln!(
        s,
        "| policy | {} |",
        cats.iter()
            .map(|c| c.as_str())
            .collect::<Vec<_>>()
            .join(" | ")
    );
    let _ = writeln!(s, "|---|{}", "---|".repeat(cats.len()));
    for a in aggs {
        let cells: Vec<String> = cats
            .iter()
            .map(|c| match a.per_category.get(*c) {
                Some(st) => format!("{:.2} ({}/{})", st.sr, st.successes, st.episodes),
                None => "-".to_string(),
            })
            .collect();
        let _ = writeln!(s, "| {} | {} |", a.policy, cells.join(" | "));
    }
    let _ = writeln!(
        s,
        "\n{} Depth noise σ = {} per m. Wall time {:.0} s.",
        detector_md(config.detector_profile.as_str(), &config.detector),
        config.depth_noise_sigma_m_per_m,
        wall_s
    );
    s
}

/// Every detector parameter, in one paragraph.
pub fn detector_md(profile: &str, d: &DetectorConfig) -> String {
    let pairs: Vec<String> = d
        .lookalikes
        .iter()
        .map(|(goal, alikes)| format!("{goal} ← {}", alikes.join(", ")))
        .collect();
    format!(
        "Detector profile `{profile}`: miss = clamp({} + {}·d + {}·a_ref/(a + a_ref), 0, {}), a_ref = {}, objects under {} px unseen; confusion rate {} (scores N({}, {})) within {:?}; true scores N({}, {}); goal false positives {} per frame (sticky {}, scores {:?}); persistent look-alikes in {} of episodes, up to {} per episode, reported as the goal in {} of the frames that see them at true scores ({}); bursts of {:?} hallucinated goal frames starting at {} per frame.",
        d.miss_base,
        d.miss_per_m,
        d.miss_small,
        d.miss_max,
        d.area_ref_frac,
        d.min_pixels,
        d.confusion_rate,
        d.confused_score_mean,
        d.confused_score_sd,
        d.confusion_groups,
        d.score_mean,
        d.score_sd,
        d.false_positive_rate,
        d.sticky_prob,
        d.false_positive_score_range,
        d.lookalike_episode_prob,
        d.lookalike_instances,
        d.lookalike_frame_prob,
        pairs.join("; "),
        d.burst_frames,
        d.burst_rate,
    )
}

pub fn results_json(config: &RunConfig, results: &[EpisodeResult]) -> anyhow::Result<String> {
    let aggs = aggregates(config, results);
    let mut rows: Vec<EpisodeRow<'_>> = results
        .iter()
        .map(|r| EpisodeRow {
            episode: &r.episode,
            policy: &r.policy,
            success: r.success,
            success_straight_line: r.success_straight_line,
            spl: round4(r.spl),
            soft_spl: round4(r.soft_spl),
            steps: r.steps,
            path_length_m: round4(r.path_length_m),
            final_distance_m: round4(r.final_distance_m),
            final_geodesic_m: round4(r.final_geodesic_m),
            stop_called: r.stop_called,
            false_positive_stop: r.false_positive_stop,
            unreached_goal_stop: r.unreached_goal_stop,
            goal_seen_step: r.goal_seen_step,
            true_goal_rejected: r.true_goal_rejected,
            rejections: &r.rejections,
            collisions: r.collisions,
            collided_with: &r.collided_with,
            service_errors: r.service_errors,
            end_reason: &r.end_reason,
            reasoner_traffic: r.reasoner_traffic.as_ref(),
        })
        .collect();
    rows.sort_by(|a, b| a.policy.cmp(b.policy).then(a.episode.id.cmp(&b.episode.id)));
    Ok(serde_json::to_string_pretty(&Results {
        config,
        aggregates: &aggs,
        episodes: rows,
    })?)
}

fn sr_svg(aggs: &[Aggregate]) -> String {
    let mut cats: Vec<&String> = aggs.iter().flat_map(|a| a.per_category.keys()).collect();
    cats.sort();
    cats.dedup();
    let colours = [
        "#4477aa", "#ee6677", "#228833", "#ccbb44", "#66ccee", "#aa3377",
    ];
    let (w, h, left, bottom) = (120.0 + 110.0 * cats.len() as f64, 320.0, 50.0, 260.0);
    let group_w = 90.0;
    let bar_w = group_w / aggs.len().max(1) as f64;
    let mut s = format!(
        "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{w}\" height=\"{h}\" font-family=\"sans-serif\" font-size=\"12\">\n"
    );
    let _ = writeln!(
        s,
        "<text x=\"{left}\" y=\"16\" font-size=\"14\">Success rate by goal category</text>"
    );
    for i in 0..=4 {
        let y = bottom - 200.0 * f64::from(i) / 4.0;
        let _ = writeln!(
            s,
            "<line x1=\"{left}\" y1=\"{y}\" x2=\"{}\" y2=\"{y}\" stroke=\"#ddd\"/><text x=\"10\" y=\"{}\">{:.2}</text>",
            w - 10.0,
            y + 4.0,
            f64::from(i) / 4.0
        );
    }
    for (ci, c) in cats.iter().enumerate() {
        let gx = left + 10.0 + ci as f64 * 110.0;
        for (pi, a) in aggs.iter().enumerate() {
            let sr = a.per_category.get(*c).map(|st| st.sr).unwrap_or(0.0);
            let bh = 200.0 * sr;
            let _ = writeln!(
                s,
                "<rect x=\"{:.1}\" y=\"{:.1}\" width=\"{:.1}\" height=\"{:.1}\" fill=\"{}\"><title>{} {}: {:.2}</title></rect>",
                gx + pi as f64 * bar_w,
                bottom - bh,
                bar_w - 2.0,
                bh,
                colours[pi % colours.len()],
                a.policy,
                c,
                sr
            );
        }
        let _ = writeln!(
            s,
            "<text x=\"{:.1}\" y=\"{}\">{}</text>",
            gx,
            bottom + 16.0,
            c
        );
    }
    for (pi, a) in aggs.iter().enumerate() {
        let x = left + pi as f64 * 150.0;
        let _ = writeln!(
            s,
            "<rect x=\"{x}\" y=\"290\" width=\"12\" height=\"12\" fill=\"{}\"/><text x=\"{}\" y=\"301\">{}</text>",
            colours[pi % colours.len()],
            x + 16.0,
            a.policy
        );
    }
    s.push_str("</svg>\n");
    s
}

fn episode_svg(env: &HouseEnv, r: &EpisodeResult) -> String {
    let Some((lo, hi)) = env.house.floor_bounds_m() else {
        return String::new();
    };
    let scale = 40.0;
    let margin = 20.0;
    let (w, h) = (
        (hi[0] - lo[0]) * scale + 2.0 * margin,
        (hi[1] - lo[1]) * scale + 2.0 * margin + 20.0,
    );
    let px = |p: [f64; 2]| {
        (
            (p[0] - lo[0]) * scale + margin,
            (hi[1] - p[1]) * scale + margin + 20.0,
        )
    };
    let mut s = format!(
        "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{w:.0}\" height=\"{h:.0}\" font-family=\"sans-serif\" font-size=\"12\">\n<rect width=\"100%\" height=\"100%\" fill=\"white\"/>\n"
    );
    let _ = writeln!(
        s,
        "<text x=\"{margin}\" y=\"14\">{} · {} · goal {} · {} in {} steps</text>",
        r.episode.id,
        r.policy,
        r.episode.goal,
        if r.success { "success" } else { "failure" },
        r.steps
    );
    for room in &env.house.rooms {
        let pts = svg_points(room.floor_polygon_m.iter().copied(), &px);
        let _ = writeln!(
            s,
            "<polygon points=\"{}\" fill=\"#f4f1ea\" stroke=\"none\"/>",
            pts
        );
    }
    for wall in &env.house.walls {
        for b in wall.solid_boxes() {
            if b.bottom_m() > 1.5 {
                continue;
            }
            let corners = box_corners(&b);
            let pts = svg_points(corners.iter().copied(), &px);
            let _ = writeln!(s, "<polygon points=\"{}\" fill=\"#333\"/>", pts);
        }
    }
    for o in &env.house.objects {
        let b = o.as_box();
        let is_goal = o.category == r.episode.goal;
        let pts = svg_points(box_corners(&b).iter().copied(), &px);
        let _ = writeln!(
            s,
            "<polygon points=\"{}\" fill=\"{}\" stroke=\"#888\" stroke-width=\"0.5\"><title>{}</title></polygon>",
            pts,
            if is_goal { "#f39c12" } else { "#c8c8c8" },
            o.category
        );
    }
    let pts = svg_points(r.trajectory.iter().copied(), &px);
    let _ = writeln!(
        s,
        "<polyline points=\"{}\" fill=\"none\" stroke=\"#2c6fdb\" stroke-width=\"2\"/>",
        pts
    );
    let (sx, sy) = px(r.episode.start_xy_m);
    let _ = writeln!(
        s,
        "<circle cx=\"{sx:.1}\" cy=\"{sy:.1}\" r=\"5\" fill=\"#27ae60\"><title>start</title></circle>"
    );
    if let Some(end) = r.trajectory.last() {
        let (ex, ey) = px(*end);
        let _ = writeln!(
            s,
            "<circle cx=\"{ex:.1}\" cy=\"{ey:.1}\" r=\"5\" fill=\"{}\"><title>end</title></circle>",
            if r.success { "#27ae60" } else { "#c0392b" }
        );
    }
    s.push_str("</svg>\n");
    s
}

/// `x,y x,y ...` in pixels, for SVG `points` attributes.
fn svg_points(
    points: impl Iterator<Item = [f64; 2]>,
    px: &impl Fn([f64; 2]) -> (f64, f64),
) -> String {
    points
        .map(|p| {
            let (x, y) = px(p);
            format!("{x:.1},{y:.1}")
        })
        .collect::<Vec<_>>()
        .join(" ")
}

fn box_corners(b: &super::scene::OrientedBox) -> [[f64; 2]; 4] {
    let (s, c) = b.yaw_rad.sin_cos();
    let [hx, hy, _] = b.half_extents_m;
    let [cx, cy, _] = b.center_m;
    [(-hx, -hy), (hx, -hy), (hx, hy), (-hx, hy)]
        .map(|(x, y)| [cx + c * x - s * y, cy + s * x + c * y])
}

/// LLM traffic per policy (runs with `--reasoner llm`): questions dispatched to the
/// endpoint for the sessions versus the requests the paper's protocol would have sent
/// without a cache (`uncached_protocol_requests`). Empty when no episode reported traffic.
pub fn traffic_md(results: &[EpisodeResult]) -> String {
    let mut per: std::collections::BTreeMap<&str, (u64, u64, u64, u64, u64)> = Default::default();
    for r in results {
        if let Some(t) = &r.reasoner_traffic {
            let e = per.entry(r.policy.as_str()).or_default();
            e.0 += 1;
            e.1 += t.llm_calls;
            e.2 += t.llm_questions;
            e.3 += t.llm_fallbacks;
            e.4 += t.uncached_protocol_requests;
        }
    }
    if per.is_empty() {
        return String::new();
    }
    let mut s = String::from(
        "
LLM traffic per episode (mean): questions dispatched to the endpoint, distinct questions asked of the pool, questions the embedded reasoner answered because the LLM failed, and the paper's protocol without a cache (one batched edge prompt per frame with new objects, four chain-of-thought prompts per subgraph per frame that used subgraph scores).

| policy | episodes | dispatched | asked | fallbacks | paper protocol, uncached | reduction |
|---|---|---|---|---|---|---|
",
    );
    for (policy, (n, calls, asked, fallbacks, naive)) in per {
        let mean = |x: u64| x as f64 / n.max(1) as f64;
        let _ = writeln!(
            s,
            "| {policy} | {n} | {:.1} | {:.1} | {:.1} | {:.1} | {:.1}x |",
            mean(calls),
            mean(asked),
            mean(fallbacks),
            mean(naive),
            naive as f64 / calls.max(1) as f64
        );
    }
    s
}

/// Writes every output under `dir` and returns the Markdown summary. Top-down maps are
/// drawn for each policy's first three episodes and for every episode whose id starts with
/// `save_maps`.
pub fn write_all(
    dir: &Path,
    config: &RunConfig,
    results: &[EpisodeResult],
    envs: &[(Arc<HouseEnv>, Vec<Episode>)],
    wall_s: f64,
    save_maps: Option<&str>,
) -> anyhow::Result<String> {
    std::fs::create_dir_all(dir.join("maps"))?;
    let aggs = aggregates(config, results);
    std::fs::write(dir.join("results.json"), results_json(config, results)?)?;
    let mut md = markdown(config, &aggs, wall_s);
    md.push_str(&traffic_md(results));
    std::fs::write(dir.join("summary.md"), &md)?;
    let episodes = results.len();
    let stage = |k: usize| {
        let mut v: Vec<f64> = results
            .iter()
            .flat_map(|r| r.service_ms.iter().map(move |t| t[k]))
            .collect();
        v.sort_by(f64::total_cmp);
        let at = |q: f64| {
            v.get(((v.len().max(1) - 1) as f64 * q).round() as usize)
                .copied()
                .unwrap_or(0.0)
        };
        serde_json::json!({"p50_ms": at(0.5), "p95_ms": at(0.95), "max_ms": at(1.0)})
    };
    std::fs::write(
        dir.join("timing.json"),
        serde_json::to_string_pretty(&serde_json::json!({
            "wall_s": wall_s,
            "episodes": episodes,
            "steps": results.iter().map(|r| u64::from(r.steps)).sum::<u64>(),
            "service_map": stage(0),
            "service_plan": stage(1),
            "service_total": stage(2),
        }))?,
    )?;
    std::fs::write(dir.join("sr_by_category.svg"), sr_svg(&aggs))?;
    for policy in &config.policies {
        let mine = || results.iter().filter(|r| &r.policy == policy);
        let picked = mine().take(3).chain(
            mine()
                .skip(3)
                .filter(|r| save_maps.is_some_and(|prefix| r.episode.id.starts_with(prefix))),
        );
        for r in picked {
            if let Some((env, _)) = envs.iter().find(|(e, _)| e.house.id == r.episode.house_id) {
                let name = format!("{}_{}.svg", policy, r.episode.id);
                std::fs::write(dir.join("maps").join(name), episode_svg(env, r))?;
            }
        }
    }
    Ok(md)
}
