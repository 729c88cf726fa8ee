//! `sgnav bench`, section "graph update": the scene-graph update for a frame with 10
//! detections on a 200-object graph, with its reasoner traffic, then the same update on
//! graphs of 500 and 1,000 objects, so how its cost grows with the graph is read off one run.

use crate::bench::{BenchArgs, Summary, row, summarize};

/// `frames` timed updates of the bench scene; their summary and the detections per frame.
fn timed_updates(scene: &mut sgnav_core::scenes::BenchScene, frames: usize) -> (Summary, usize) {
    let mut ms = Vec::new();
    let mut detections = 0;
    for i in 0..frames {
        let r = scene.step(1000 + i as u64);
        detections = r.detections;
        ms.push(r.duration.as_secs_f64() * 1e3);
    }
    (summarize(ms), detections)
}

/// Scene-graph update for a frame with 10 detections on a graph of 200 objects, and the
/// reasoner traffic per confirmed object.
pub(crate) fn graph_bench(args: &BenchArgs) -> anyhow::Result<()> {
    let mut scene = sgnav_core::scenes::bench_scene(200, 10).map_err(|e| anyhow::anyhow!("{e}"))?;
    let seeded = scene.graph.stats();
    let (summary, detections) = timed_updates(&mut scene, args.frames);
    let median = summary.median;
    row(
        &format!("graph update ({detections} detections, 200 objects)"),
        summary,
    );
    let stats = scene.graph.stats();
    println!(
        "graph: {} objects, {} edges; confirming all 200 at once asked {} pairs in {} batched relation requests ({:.1} pairs per request, chunk 32); the {} re-observation frames after it asked {} more",
        stats.objects,
        stats.edges,
        seeded.pairs_asked,
        seeded.relation_requests,
        seeded.pairs_asked as f64 / seeded.relation_requests.max(1) as f64,
        args.frames,
        stats.relation_requests - seeded.relation_requests
    );
    graph_scaling(args, median)
}

/// The same update on graphs of 500 and 1,000 objects (the apartment grows with them), so
/// the growth of its cost with the object count is read off one run: linear growth is x2.5
/// and x5 the 200-object median.
fn graph_scaling(args: &BenchArgs, median_200_ms: f64) -> anyhow::Result<()> {
    for objects in [500usize, 1000] {
        let mut scene =
            sgnav_core::scenes::bench_scene(objects, 10).map_err(|e| anyhow::anyhow!("{e}"))?;
        let (s, detections) = timed_updates(&mut scene, args.frames);
        let in_graph = scene.graph.stats().objects;
        row(
            &format!("graph update ({detections} detections, {in_graph} objects)"),
            s,
        );
        println!(
            "  x{:.2} the 200-object median for x{:.1} the objects (linear: x{:.1})",
            s.median / median_200_ms,
            objects as f64 / 200.0,
            objects as f64 / 200.0
        );
    }
    Ok(())
}
