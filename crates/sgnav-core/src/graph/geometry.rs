//! Spatial relations read off two axis-aligned boxes, used to verify (and, where the
//! reasoner had nothing, to supply) the relation of two objects seen in one frame.
//!
//! The paper asks a VLM whether a short-range relation holds; boxes answer the vertical and
//! proximity relations exactly and cheaply, and say nothing about orientation ("behind",
//! "opposite to"), which are kept unless the boxes contradict them outright.

use super::config::EdgeConfig;

/// Axis-aligned box, world metres.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Aabb {
    pub min: [f32; 3],
    pub max: [f32; 3],
}

impl Aabb {
    fn footprint_area(&self) -> f32 {
        (self.max[0] - self.min[0]).max(0.0) * (self.max[1] - self.min[1]).max(0.0)
    }

    fn volume(&self) -> f32 {
        self.footprint_area() * (self.max[2] - self.min[2]).max(0.0)
    }

    fn footprint_overlap(&self, o: &Aabb) -> f32 {
        let dx = (self.max[0].min(o.max[0]) - self.min[0].max(o.min[0])).max(0.0);
        let dy = (self.max[1].min(o.max[1]) - self.min[1].max(o.min[1])).max(0.0);
        dx * dy
    }

    fn within(&self, o: &Aabb, tol: f32) -> bool {
        let lower = self.min.iter().zip(o.min).all(|(s, m)| *s >= m - tol);
        let upper = self.max.iter().zip(o.max).all(|(s, m)| *s <= m + tol);
        lower && upper
    }

    /// Per-axis separation, 0 where the boxes overlap on that axis.
    fn separation(&self, o: &Aabb) -> [f32; 3] {
        let mut out = [0.0; 3];
        for (((s, lo), hi), (olo, ohi)) in out
            .iter_mut()
            .zip(self.min)
            .zip(self.max)
            .zip(o.min.iter().zip(o.max))
        {
            *s = (olo - hi).max(lo - ohi).max(0.0);
        }
        out
    }

    /// Euclidean distance between the boxes, 0 when they touch or overlap.
    pub fn gap_m(&self, o: &Aabb) -> f32 {
        let [x, y, z] = self.separation(o);
        (x * x + y * y + z * z).sqrt()
    }

    /// Gap in the floor plane only.
    pub fn footprint_gap_m(&self, o: &Aabb) -> f32 {
        let [x, y, _] = self.separation(o);
        (x * x + y * y).sqrt()
    }
}

/// Relation of box `a` to box `b`, most specific first.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum BoxRelation {
    /// `a` rests on `b`.
    On,
    /// `b` rests on `a`.
    Under,
    Inside,
    Contains,
    Above,
    Below,
    NextTo,
    Near,
    Far,
}

impl BoxRelation {
    /// The relation as an edge label; `None` for boxes too far apart to relate.
    pub fn as_relation(self) -> Option<&'static str> {
        Some(match self {
            Self::On => "on",
            Self::Under => "under",
            Self::Inside => "inside",
            Self::Contains => "contains",
            Self::Above => "above",
            Self::Below => "below",
            Self::NextTo => "next to",
            Self::Near => "near",
            Self::Far => return None,
        })
    }

    fn is_stacked(self) -> bool {
        matches!(self, Self::On | Self::Under | Self::Inside | Self::Contains)
    }
}

pub(crate) fn box_relation(a: &Aabb, b: &Aabb, cfg: &EdgeConfig) -> BoxRelation {
    let tol = cfg.contact_tolerance_m;
    if a.within(b, tol) && a.volume() < b.volume() {
        return BoxRelation::Inside;
    }
    if b.within(a, tol) && b.volume() < a.volume() {
        return BoxRelation::Contains;
    }
    let overlap = a.footprint_overlap(b);
    let covers = |upper: &Aabb| {
        let area = upper.footprint_area();
        area > 0.0 && overlap >= cfg.on_footprint_fraction * area
    };
    if (a.min[2] - b.max[2]).abs() <= tol && covers(a) {
        return BoxRelation::On;
    }
    if (b.min[2] - a.max[2]).abs() <= tol && covers(b) {
        return BoxRelation::Under;
    }
    let smaller = a.footprint_area().min(b.footprint_area());
    let stacked = smaller > 0.0 && overlap >= cfg.on_footprint_fraction * smaller;
    if stacked && a.min[2] > b.max[2] + tol {
        return BoxRelation::Above;
    }
    if stacked && b.min[2] > a.max[2] + tol {
        return BoxRelation::Below;
    }
    let gap = a.gap_m(b);
    if gap <= cfg.next_to_m {
        BoxRelation::NextTo
    } else if gap <= cfg.near_m {
        BoxRelation::Near
    } else {
        BoxRelation::Far
    }
}

/// What the boxes say about a claimed relation.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Verdict {
    Consistent,
    /// The boxes cannot check it (orientation, function) and do not rule it out.
    Unverifiable,
    Contradicted,
}

pub(crate) fn judge(relation: &str, g: BoxRelation) -> Verdict {
    use BoxRelation as B;
    let holds = |ok: bool| {
        if ok {
            Verdict::Consistent
        } else {
            Verdict::Contradicted
        }
    };
    match relation {
        "on" => holds(g == B::On),
        "under" => holds(g == B::Under),
        "above" => holds(matches!(g, B::On | B::Above)),
        "below" => holds(matches!(g, B::Under | B::Below)),
        "inside" => holds(g == B::Inside),
        "contains" => holds(g == B::Contains),
        "next to" => holds(g == B::NextTo),
        // Stacked boxes are "near" too, but saying so would hide the specific relation the
        // boxes show, so the boxes' relation replaces it.
        "near" => holds(!matches!(g, B::Far) && !g.is_stacked()),
        _ if g.is_stacked() => Verdict::Contradicted,
        _ => Verdict::Unverifiable,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn b(min: [f32; 3], max: [f32; 3]) -> Aabb {
        Aabb { min, max }
    }

    #[test]
    fn box_on_table_and_the_rest() {
        let cfg = EdgeConfig::default();
        let table = b([0.0, 0.0, 0.0], [1.2, 0.8, 0.75]);
        let boxed = b([0.3, 0.3, 0.76], [0.5, 0.5, 0.9]);
        assert_eq!(box_relation(&boxed, &table, &cfg), BoxRelation::On);
        assert_eq!(box_relation(&table, &boxed, &cfg), BoxRelation::Under);
        let lamp = b([0.3, 0.3, 1.8], [0.5, 0.5, 2.0]);
        assert_eq!(box_relation(&lamp, &table, &cfg), BoxRelation::Above);
        let chair = b([1.4, 0.0, 0.0], [1.9, 0.5, 0.9]);
        assert_eq!(box_relation(&chair, &table, &cfg), BoxRelation::NextTo);
        let sofa = b([2.5, 0.0, 0.0], [4.0, 0.9, 0.8]);
        assert_eq!(box_relation(&sofa, &table, &cfg), BoxRelation::Near);
        let tv = b([6.0, 0.0, 0.5], [6.1, 1.0, 1.2]);
        assert_eq!(box_relation(&tv, &table, &cfg), BoxRelation::Far);
        let book = b([0.1, 0.1, 0.3], [0.3, 0.2, 0.5]);
        let shelf = b([0.0, 0.0, 0.0], [0.9, 0.4, 1.8]);
        assert_eq!(box_relation(&book, &shelf, &cfg), BoxRelation::Inside);
        // Resting on a box only at its corner is not "on".
        let edge = b([1.1, 0.7, 0.75], [1.5, 1.1, 0.9]);
        assert_ne!(box_relation(&edge, &table, &cfg), BoxRelation::On);
    }

    #[test]
    fn verdicts() {
        assert_eq!(judge("on", BoxRelation::On), Verdict::Consistent);
        assert_eq!(judge("on", BoxRelation::NextTo), Verdict::Contradicted);
        assert_eq!(judge("above", BoxRelation::On), Verdict::Consistent);
        assert_eq!(
            judge("opposite to", BoxRelation::Far),
            Verdict::Unverifiable
        );
        assert_eq!(judge("opposite to", BoxRelation::On), Verdict::Contradicted);
        assert_eq!(judge("near", BoxRelation::Far), Verdict::Contradicted);
        assert_eq!(judge("near", BoxRelation::On), Verdict::Contradicted);
        assert_eq!(judge("near", BoxRelation::Near), Verdict::Consistent);
    }
}
