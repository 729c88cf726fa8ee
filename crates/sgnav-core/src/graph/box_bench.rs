//! Pairwise box queries of the graph as the benchmark times them: every query the graph
//! makes of a pair of objects, computed by either implementation of its geometry (hand-written
//! or parry3d), so `sgnav bench` can time both on the same pairs and count where they differ.

pub use super::geometry::{BoxImpl, BoxMath};

/// One of the box queries the graph makes of a pair of objects.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BoxQuery {
    /// The whole relation test of an edge (containment, footprint overlap, gap).
    Relation,
    Within,
    FootprintOverlap,
    Gap,
    FootprintGap,
}

/// The value one query gives for one ordered pair: the relation's index for
/// [`BoxQuery::Relation`], 0/1 for [`BoxQuery::Within`], metres or square metres otherwise.
#[inline]
fn box_query(
    a: &super::geometry::Aabb,
    b: &super::geometry::Aabb,
    q: BoxQuery,
    m: BoxMath,
    cfg: &super::EdgeConfig,
) -> f32 {
    match q {
        BoxQuery::Relation => super::geometry::box_relation_with(a, b, cfg, m) as u8 as f32,
        BoxQuery::Within => f32::from(u8::from(a.within(b, cfg.contact_tolerance_m, m.within))),
        BoxQuery::FootprintOverlap => a.footprint_overlap(b, m.footprint_overlap),
        BoxQuery::Gap => a.gap_m(b, m.gap),
        BoxQuery::FootprintGap => a.footprint_gap_m(b, m.gap),
    }
}

fn boxes_of(boxes: &[([f32; 3], [f32; 3])]) -> Vec<super::geometry::Aabb> {
    boxes
        .iter()
        .map(|&(min, max)| super::geometry::Aabb { min, max })
        .collect()
}

/// Runs `query` on every unordered pair of `boxes` (`(min, max)`, metres) computed as `math`
/// says, and returns the sum of the answers, so that a benchmark can time it and check it.
pub fn box_pairs(boxes: &[([f32; 3], [f32; 3])], query: BoxQuery, math: BoxMath) -> f64 {
    let boxes = boxes_of(boxes);
    let cfg = super::EdgeConfig::default();
    let mut sum = 0.0f64;
    for (i, a) in boxes.iter().enumerate() {
        for b in &boxes[i + 1..] {
            sum += f64::from(box_query(a, b, query, math, &cfg));
        }
    }
    sum
}

/// How two ways of computing `query` disagree on the pairs of `boxes`: the number of pairs
/// whose answers differ at all and the largest difference.
pub fn box_pairs_disagreement(
    boxes: &[([f32; 3], [f32; 3])],
    query: BoxQuery,
    first: BoxMath,
    second: BoxMath,
) -> (usize, f32) {
    let boxes = boxes_of(boxes);
    let cfg = super::EdgeConfig::default();
    let (mut differ, mut largest) = (0usize, 0.0f32);
    for (i, a) in boxes.iter().enumerate() {
        for b in &boxes[i + 1..] {
            let d =
                (box_query(a, b, query, first, &cfg) - box_query(a, b, query, second, &cfg)).abs();
            differ += usize::from(d != 0.0);
            largest = largest.max(d);
        }
    }
    (differ, largest)
}
