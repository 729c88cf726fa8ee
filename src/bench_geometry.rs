//! `sgnav bench`, section "geometry: hand-written vs parry3d": times the hand-written and the
//! parry3d implementation of each geometric hot path side by side on the same inputs, so the
//! choice of which one runs (documented in `sgnav_sim::render` and `sgnav_core`'s graph
//! geometry) can be checked on any machine.
//!
//! Implementations are interleaved iteration by iteration, so a neighbour's build slowing the
//! machine down hits all of them alike. Each row also says how far the answers differ from the
//! hand-written ones on the timed inputs.

use crate::bench::{Summary, summarize};
use sgnav_core::graph::box_bench::{BoxImpl, BoxMath, BoxQuery, box_pairs, box_pairs_disagreement};
use sgnav_core::scenes as graph_support;
use sgnav_sim::bench_support::{grid_house, grid_poses};
use sgnav_sim::camera::Intrinsics;
use sgnav_sim::parry_cast::ParryLayout;
use sgnav_sim::render::{DEFAULT_HFOV_DEG, RayBackend, RenderConfig, RenderedView, Renderer};
use std::hint::black_box;
use std::time::Instant;

/// Rows of the comparison: the name, the timings and a note on how the answers agree.
fn compare_row(name: &str, s: Summary, baseline: Option<Summary>, note: &str) {
    let ratio = baseline.map_or(String::new(), |b| {
        format!(
            "   x{:.2} median, x{:.2} p95 of hand-written",
            s.median / b.median,
            s.p95 / b.p95
        )
    });
    println!(
        "  {name:<34} median {:>9.4} ms   p95 {:>9.4} ms{ratio}{note}",
        s.median, s.p95
    );
}

fn ms_since(t: Instant) -> f64 {
    t.elapsed().as_secs_f64() * 1e3
}

/// Pixels whose instance id differs, and the largest depth difference over those that agree.
fn image_difference(a: &RenderedView, b: &RenderedView) -> (usize, f32) {
    let ids = a
        .instance
        .iter()
        .zip(&b.instance)
        .filter(|(x, y)| x != y)
        .count();
    let depth = a
        .depth_m
        .iter()
        .zip(&b.depth_m)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0f32, f32::max);
    (ids, depth)
}

fn render_section(iterations: usize) {
    let house = grid_house(5, 3, 3, 15);
    let poses = grid_poses(&house, 0, 12);
    let backends = [
        RayBackend::HandWritten,
        RayBackend::Parry(ParryLayout::CuboidBvh),
        RayBackend::Parry(ParryLayout::Compound),
        RayBackend::Parry(ParryLayout::TriMesh),
    ];
    let renderers: Vec<Renderer> = backends
        .iter()
        .map(|&backend| {
            Renderer::with_config(
                &house,
                RenderConfig {
                    backend,
                    ..RenderConfig::default()
                },
            )
        })
        .collect();
    let wall_boxes: usize = house.walls.iter().map(|w| w.solid_boxes().len()).sum();
    for (w, h) in [(160, 120), (640, 480)] {
        let k = Intrinsics::from_hfov(w, h, DEFAULT_HFOV_DEG.to_radians());
        println!(
            "render {w}x{h}: composed 3x3-room house, {} objects + {wall_boxes} wall boxes, {} poses (per frame: frustum cull, hierarchy build, all pixels)",
            house.objects.len(),
            poses.len()
        );
        let mut times: Vec<Vec<f64>> = vec![Vec::with_capacity(iterations); renderers.len()];
        for i in 0..iterations {
            let pose = &poses[i % poses.len()];
            for (r, ms) in renderers.iter().zip(times.iter_mut()) {
                let t = Instant::now();
                black_box(r.render(pose, &k));
                ms.push(ms_since(t));
            }
        }
        let mut agreement = vec![(0usize, 0.0f32); renderers.len()];
        for pose in &poses {
            let reference = renderers[0].render(pose, &k);
            for (r, agree) in renderers.iter().zip(agreement.iter_mut()).skip(1) {
                let (ids, depth) = image_difference(&reference, &r.render(pose, &k));
                agree.0 += ids;
                agree.1 = agree.1.max(depth);
            }
        }
        let baseline = times.first().map(|t| summarize(t.clone()));
        for (idx, (backend, ms)) in backends.iter().zip(times).enumerate() {
            let s = summarize(ms);
            match backend {
                RayBackend::HandWritten => compare_row("hand-written BVH (in use)", s, None, ""),
                RayBackend::Parry(layout) => {
                    let (ids, depth) = agreement[idx];
                    compare_row(
                        layout.name(),
                        s,
                        baseline,
                        &format!("; {ids} px with another id, depth within {depth:.1e} m"),
                    );
                }
            }
        }
    }
}

/// One way of computing a box query, by its row label.
type Variant = (&'static str, BoxMath);

fn graph_section(iterations: usize) -> anyhow::Result<()> {
    let scene = graph_support::bench_scene(200, 10).map_err(|e| anyhow::anyhow!("{e}"))?;
    let boxes: Vec<([f32; 3], [f32; 3])> = scene
        .graph
        .objects()
        .iter()
        .map(|o| (o.aabb_min_m, o.aabb_max_m))
        .collect();
    let pairs = boxes.len() * boxes.len().saturating_sub(1) / 2;
    println!(
        "graph box queries: all {pairs} pairs of the {}-object bench graph per pass (the edges' relation test, its parts, and the groups' footprint gap)",
        boxes.len()
    );
    let all = |how: BoxImpl| BoxMath {
        within: how,
        footprint_overlap: how,
        gap: how,
    };
    let (hand, aabb_ops, gjk) = (
        ("hand-written", all(BoxImpl::HandWritten)),
        ("parry Aabb ops", all(BoxImpl::Parry)),
        ("parry GJK on Cuboids", all(BoxImpl::ParryGjk)),
    );
    let queries: [(&str, BoxQuery, Vec<Variant>); 5] = [
        (
            "relation (all parts)",
            BoxQuery::Relation,
            vec![
                hand,
                aabb_ops,
                ("parry, GJK gap", gjk.1),
                ("as used", BoxMath::USED),
            ],
        ),
        (
            "within (inside/contains)",
            BoxQuery::Within,
            vec![hand, aabb_ops],
        ),
        (
            "footprint overlap area",
            BoxQuery::FootprintOverlap,
            vec![hand, aabb_ops],
        ),
        (
            "gap (3D distance)",
            BoxQuery::Gap,
            vec![hand, aabb_ops, gjk],
        ),
        (
            "footprint gap (groups)",
            BoxQuery::FootprintGap,
            vec![hand, aabb_ops, gjk],
        ),
    ];
    let in_use = |query: BoxQuery, math: BoxMath| match query {
        BoxQuery::Relation => math == BoxMath::USED,
        BoxQuery::Within => math.within == BoxMath::USED.within,
        BoxQuery::FootprintOverlap => math.footprint_overlap == BoxMath::USED.footprint_overlap,
        BoxQuery::Gap | BoxQuery::FootprintGap => math.gap == BoxMath::USED.gap,
    };
    for (name, query, variants) in queries {
        let mut times: Vec<Vec<f64>> = vec![Vec::with_capacity(iterations); variants.len()];
        for _ in 0..iterations {
            for ((_, math), ms) in variants.iter().zip(times.iter_mut()) {
                let t = Instant::now();
                black_box(box_pairs(black_box(&boxes), query, *math));
                ms.push(ms_since(t));
            }
        }
        println!(" {name}:");
        let baseline = times.first().map(|t| summarize(t.clone()));
        for (k, ((label, math), ms)) in variants.iter().zip(times).enumerate() {
            let s = summarize(ms);
            let label = if in_use(query, *math) && *label != "as used" {
                format!("{label} (in use)")
            } else {
                label.to_string()
            };
            if k == 0 {
                compare_row(&label, s, None, "");
            } else {
                let (differ, largest) = box_pairs_disagreement(&boxes, query, hand.1, *math);
                compare_row(
                    &label,
                    s,
                    baseline,
                    &format!("; {differ} pairs differ, by at most {largest:.1e}"),
                );
            }
        }
    }
    Ok(())
}

/// The section's entry point, called from [`crate::bench`].
pub fn run(frames: usize) -> anyhow::Result<()> {
    println!(
        "== geometry: hand-written vs parry3d (same inputs, interleaved; ratio = parry / hand-written)"
    );
    render_section(frames.clamp(12, 60));
    graph_section(frames.clamp(10, 200))
}
