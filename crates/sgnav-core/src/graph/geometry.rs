//! Spatial relations read off two axis-aligned boxes, used to verify (and, where the
//! reasoner had nothing, to supply) the relation of two objects seen in one frame.
//!
//! The paper asks a VLM whether a short-range relation holds; boxes answer the vertical and
//! proximity relations exactly and cheaply, and say nothing about orientation ("behind",
//! "opposite to"), which are kept unless the boxes contradict them outright.
//!
//! Each box query exists twice, hand-written and on parry3d, and [`BoxMath::USED`] picks per
//! query the one the graph runs: parry where `sgnav bench` measured it no slower on the
//! graph's own inputs (all 19,900 pairs of the 200-object bench graph), the hand-written code
//! where parry was slower. Release build, 2-core dev machine, one pass over all pairs:
//!
//! | query (median / p95, ms)   | hand-written  | parry AABB ops         | parry GJK        | used         |
//! |----------------------------|---------------|------------------------|------------------|--------------|
//! | within (inside, contains)  | 0.037 / 0.046 | 0.022 / 0.024 (x0.60)  | -                | parry        |
//! | footprint overlap area     | 0.035 / 0.036 | 0.207 / 0.229 (x5.84)  | -                | hand-written |
//! | gap, 3D                    | 0.065 / 0.073 | 0.083 / 0.098 (x1.29)  | 4.39 / 8.0 (x68) | hand-written |
//! | footprint gap (groups)     | 0.053 / 0.063 | 0.083 / 0.091 (x1.56)  | 3.22 / 5.9 (x61) | hand-written |
//! | whole relation test        | 0.301 / 0.349 | 0.398 / 0.436 (x1.32)  | 4.76 / 7.5 (x16) | 0.250 / 0.297 (x0.83) |
//!
//! "parry AABB ops" are `Aabb::contains` on the grown box, `Aabb::intersection` of the
//! footprints, and `distance_to_local_point` of the origin to the boxes' Minkowski difference;
//! all three answer exactly what the hand-written code does, to the bit, so the mix in use
//! changes no graph result.
//!
//! Only parry's general convex distance (GJK) gives the true gap of two boxes: parry's
//! cuboid-cuboid `query::distance` (0.25.3) projects one support corner
//! and overestimates the gap of boxes offset on two axes (1 m cubes 1 m apart in x and y: 2.24
//! instead of 1.41 m), so the graph never calls it. The "resting on" test compares two face
//! heights and a footprint fraction; parry's `contact` answers another question (the deepest
//! axis of penetration), so that test stays as it is.

use parry3d::bounding_volume::{Aabb as ParryAabb, BoundingVolume};
use parry3d::math::{Isometry, Point, Vector};
use parry3d::query::PointQuery;
use parry3d::shape::Cuboid;

use super::config::EdgeConfig;

/// Axis-aligned box, world metres.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Aabb {
    pub min: [f32; 3],
    pub max: [f32; 3],
}

/// Who computes one box query.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BoxImpl {
    HandWritten,
    /// parry3d's AABB operations (containment, intersection, point distance).
    Parry,
    /// parry3d's GJK distance between two `Cuboid`s (the gap queries only; elsewhere it means
    /// [`BoxImpl::Parry`]).
    ParryGjk,
}

/// The implementation of each box query that [`box_relation`] and the groups use.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct BoxMath {
    /// "Inside" / "contains": one box within another, with tolerance.
    pub within: BoxImpl,
    /// Area of the overlap of the two footprints.
    pub footprint_overlap: BoxImpl,
    /// Euclidean gap in 3D and in the floor plane.
    pub gap: BoxImpl,
}

impl BoxMath {
    pub const HAND_WRITTEN: BoxMath = BoxMath {
        within: BoxImpl::HandWritten,
        footprint_overlap: BoxImpl::HandWritten,
        gap: BoxImpl::HandWritten,
    };
    /// What the graph runs; see the module doc for the measurements behind it.
    pub const USED: BoxMath = BoxMath {
        within: BoxImpl::Parry,
        footprint_overlap: BoxImpl::HandWritten,
        gap: BoxImpl::HandWritten,
    };
}

impl Aabb {
    fn parry(&self) -> ParryAabb {
        ParryAabb::new(Point::from(self.min), Point::from(self.max))
    }

    /// The footprint as a box of zero height at z = 0.
    fn parry_footprint(&self) -> ParryAabb {
        ParryAabb::new(
            Point::new(self.min[0], self.min[1], 0.0),
            Point::new(self.max[0], self.max[1], 0.0),
        )
    }

    fn footprint_area(&self) -> f32 {
        (self.max[0] - self.min[0]).max(0.0) * (self.max[1] - self.min[1]).max(0.0)
    }

    fn volume(&self) -> f32 {
        self.footprint_area() * (self.max[2] - self.min[2]).max(0.0)
    }

    /// Area of the footprints' overlap, 0 when they are disjoint.
    pub fn footprint_overlap(&self, o: &Aabb, how: BoxImpl) -> f32 {
        match how {
            BoxImpl::HandWritten => {
                let dx = (self.max[0].min(o.max[0]) - self.min[0].max(o.min[0])).max(0.0);
                let dy = (self.max[1].min(o.max[1]) - self.min[1].max(o.min[1])).max(0.0);
                dx * dy
            }
            BoxImpl::Parry | BoxImpl::ParryGjk => self
                .parry_footprint()
                .intersection(&o.parry_footprint())
                .map_or(0.0, |i| {
                    let e = i.extents();
                    e.x * e.y
                }),
        }
    }

    /// Whether `self` lies in `o` grown by `tol` on every side.
    pub fn within(&self, o: &Aabb, tol: f32, how: BoxImpl) -> bool {
        match how {
            BoxImpl::HandWritten => {
                let lower = self.min.iter().zip(o.min).all(|(s, m)| *s >= m - tol);
                let upper = self.max.iter().zip(o.max).all(|(s, m)| *s <= m + tol);
                lower && upper
            }
            // `o` grown by hand rather than by `loosened`, which panics on a negative `tol`.
            BoxImpl::Parry | BoxImpl::ParryGjk => {
                let grown = ParryAabb::new(
                    Point::from(o.min.map(|m| m - tol)),
                    Point::from(o.max.map(|m| m + tol)),
                );
                grown.contains(&self.parry())
            }
        }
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

    /// `o` minus `self` (Minkowski difference), with `keep_z` false flattening it to the floor
    /// plane: its distance from the origin is the boxes' gap.
    fn parry_difference(&self, o: &Aabb, keep_z: bool) -> ParryAabb {
        let z = if keep_z { 1.0 } else { 0.0 };
        ParryAabb::new(
            Point::new(
                o.min[0] - self.max[0],
                o.min[1] - self.max[1],
                z * (o.min[2] - self.max[2]),
            ),
            Point::new(
                o.max[0] - self.min[0],
                o.max[1] - self.min[1],
                z * (o.max[2] - self.min[2]),
            ),
        )
    }

    /// The box as a parry cuboid and its placement, flattened to zero height at z = 0 unless
    /// `keep_z`.
    fn parry_cuboid(&self, keep_z: bool) -> (Isometry<f32>, Cuboid) {
        let z = if keep_z { 1.0 } else { 0.0 };
        let c = [0, 1, 2].map(|k| 0.5 * (self.min[k] + self.max[k]));
        let h = [0, 1, 2].map(|k| (0.5 * (self.max[k] - self.min[k])).max(0.0));
        (
            Isometry::translation(c[0], c[1], z * c[2]),
            Cuboid::new(Vector::new(h[0], h[1], z * h[2])),
        )
    }

    fn gap_with(&self, o: &Aabb, keep_z: bool, how: BoxImpl) -> f32 {
        match how {
            BoxImpl::HandWritten => {
                let [x, y, z] = self.separation(o);
                let z = if keep_z { z } else { 0.0 };
                (x * x + y * y + z * z).sqrt()
            }
            BoxImpl::Parry => self
                .parry_difference(o, keep_z)
                .distance_to_local_point(&Point::origin(), true),
            BoxImpl::ParryGjk => {
                let (pa, ca) = self.parry_cuboid(keep_z);
                let (pb, cb) = o.parry_cuboid(keep_z);
                parry3d::query::details::distance_support_map_support_map(
                    &pa.inv_mul(&pb),
                    &ca,
                    &cb,
                )
            }
        }
    }

    /// Euclidean distance between the boxes, 0 when they touch or overlap.
    pub fn gap_m(&self, o: &Aabb, how: BoxImpl) -> f32 {
        self.gap_with(o, true, how)
    }

    /// Gap in the floor plane only.
    pub fn footprint_gap_m(&self, o: &Aabb, how: BoxImpl) -> f32 {
        self.gap_with(o, false, how)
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
    box_relation_with(a, b, cfg, BoxMath::USED)
}

/// [`box_relation`] with each box query computed as `math` says.
pub(crate) fn box_relation_with(
    a: &Aabb,
    b: &Aabb,
    cfg: &EdgeConfig,
    math: BoxMath,
) -> BoxRelation {
    let tol = cfg.contact_tolerance_m;
    if a.within(b, tol, math.within) && a.volume() < b.volume() {
        return BoxRelation::Inside;
    }
    if b.within(a, tol, math.within) && b.volume() < a.volume() {
        return BoxRelation::Contains;
    }
    let overlap = a.footprint_overlap(b, math.footprint_overlap);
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
    let gap = a.gap_m(b, math.gap);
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

    /// Every box query answers the same whichever implementation computes it: to the bit for
    /// the hand-written code and parry's AABB operations, within GJK's tolerance for GJK.
    #[test]
    fn implementations_agree() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let cfg = EdgeConfig::default();
        let boxes: Vec<Aabb> = (0..120)
            .map(|_| {
                let min: [f32; 3] = std::array::from_fn(|_| rng.gen_range(0.0..4.0));
                let size: [f32; 3] = std::array::from_fn(|_| rng.gen_range(0.02..1.5));
                b(min, std::array::from_fn(|k| min[k] + size[k]))
            })
            .collect();
        let hand = BoxMath::HAND_WRITTEN;
        let with = |how| BoxMath {
            within: how,
            footprint_overlap: how,
            gap: how,
        };
        let tol = cfg.contact_tolerance_m;
        for x in &boxes {
            for y in &boxes {
                for how in [BoxImpl::Parry, BoxImpl::ParryGjk] {
                    assert_eq!(
                        x.within(y, tol, how),
                        x.within(y, tol, BoxImpl::HandWritten)
                    );
                    assert_eq!(
                        x.footprint_overlap(y, how).to_bits(),
                        x.footprint_overlap(y, BoxImpl::HandWritten).to_bits()
                    );
                }
                let g = x.gap_m(y, BoxImpl::HandWritten);
                let fg = x.footprint_gap_m(y, BoxImpl::HandWritten);
                assert_eq!(x.gap_m(y, BoxImpl::Parry).to_bits(), g.to_bits());
                assert_eq!(x.footprint_gap_m(y, BoxImpl::Parry).to_bits(), fg.to_bits());
                assert!((x.gap_m(y, BoxImpl::ParryGjk) - g).abs() < 1e-2);
                assert!((x.footprint_gap_m(y, BoxImpl::ParryGjk) - fg).abs() < 1e-2);
                let r = box_relation_with(x, y, &cfg, hand);
                assert_eq!(box_relation_with(x, y, &cfg, with(BoxImpl::Parry)), r);
                assert_eq!(box_relation(x, y, &cfg), r);
            }
        }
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
