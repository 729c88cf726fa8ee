//! Sparse voxel sets: an object's shape as sorted packed voxel keys.
//!
//! A sorted `Vec<u64>` instead of a hash set: 8 bytes a voxel, deterministic iteration, a
//! linear-time union, and because z is the lowest field of a key, the three voxels of one
//! (x, y) column are adjacent, so a "within one voxel" test is 9 binary searches rather
//! than 27 probes.

use super::union_find::DisjointSets;
use nalgebra::Point3;

/// Bits per axis of a packed key: ±2^20 voxels, ±26 km at 2.5 cm, far beyond any map.
const AXIS_BITS: u32 = 21;
const AXIS_OFFSET: i64 = 1 << (AXIS_BITS - 1);
const AXIS_MASK: u64 = (1 << AXIS_BITS) - 1;

/// Integer voxel coordinates.
pub(crate) type VoxelIndex = [i64; 3];

/// Inclusive index bounds of a non-empty set.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub(crate) struct VoxelBounds {
    pub min: VoxelIndex,
    pub max: VoxelIndex,
}

impl VoxelBounds {
    /// Whether `i` lies within the bounds grown by `margin` voxels on every side.
    #[inline]
    pub fn contains_with_margin(&self, i: VoxelIndex, margin: i64) -> bool {
        (0..3).all(|a| {
            let (Some(lo), Some(hi), Some(v)) = (self.min.get(a), self.max.get(a), i.get(a)) else {
                return false;
            };
            *v >= lo - margin && *v <= hi + margin
        })
    }

    /// Box corners in metres (outer faces of the extreme voxels).
    pub fn aabb_m(&self, voxel_m: f32) -> ([f32; 3], [f32; 3]) {
        let lo = self.min.map(|v| v as f32 * voxel_m);
        let hi = self.max.map(|v| (v + 1) as f32 * voxel_m);
        (lo, hi)
    }
}

#[inline]
pub(crate) fn pack(i: VoxelIndex) -> Option<u64> {
    let mut key = 0u64;
    for v in i {
        let shifted = v.checked_add(AXIS_OFFSET)?;
        if !(0..(1i64 << AXIS_BITS)).contains(&shifted) {
            return None;
        }
        key = (key << AXIS_BITS) | shifted as u64;
    }
    Some(key)
}

#[inline]
pub(crate) fn unpack(key: u64) -> VoxelIndex {
    let field = |shift: u32| ((key >> shift) & AXIS_MASK) as i64 - AXIS_OFFSET;
    [field(2 * AXIS_BITS), field(AXIS_BITS), field(0)]
}

/// The voxel holding a point; `None` for non-finite or absurdly distant points.
#[inline]
pub(crate) fn index_of(p: &Point3<f32>, voxel_m: f32) -> Option<VoxelIndex> {
    let q = [p.x, p.y, p.z].map(|c| (c / voxel_m).floor());
    if q.iter()
        .all(|c| c.is_finite() && c.abs() < AXIS_OFFSET as f32)
    {
        Some(q.map(|c| c as i64))
    } else {
        None
    }
}

/// A well-mixed 64-bit hash (splitmix64), the sampling order of [`VoxelSet::union_capped`].
#[inline]
fn mix(key: u64) -> u64 {
    let mut z = key.wrapping_add(0x9e37_79b9_7f4a_7c15);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

#[derive(Debug, Clone, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub(crate) struct VoxelSet {
    /// Sorted, unique.
    keys: Vec<u64>,
}

impl VoxelSet {
    pub fn from_points(points: &[Point3<f32>], voxel_m: f32) -> Self {
        let mut keys: Vec<u64> = points
            .iter()
            .filter_map(|p| index_of(p, voxel_m).and_then(pack))
            .collect();
        keys.sort_unstable();
        keys.dedup();
        Self { keys }
    }

    pub fn len(&self) -> usize {
        self.keys.len()
    }

    pub fn is_empty(&self) -> bool {
        self.keys.is_empty()
    }

    pub fn iter(&self) -> impl Iterator<Item = VoxelIndex> + '_ {
        self.keys.iter().map(|&k| unpack(k))
    }

    pub fn bounds(&self) -> Option<VoxelBounds> {
        let mut it = self.iter();
        let first = it.next()?;
        let (mut min, mut max) = (first, first);
        for i in it {
            for a in 0..3 {
                if let (Some(lo), Some(hi), Some(v)) = (min.get_mut(a), max.get_mut(a), i.get(a)) {
                    *lo = (*lo).min(*v);
                    *hi = (*hi).max(*v);
                }
            }
        }
        Some(VoxelBounds { min, max })
    }

    /// Mean of the voxel centres, metres.
    pub fn centroid_m(&self, voxel_m: f32) -> [f32; 3] {
        if self.keys.is_empty() {
            return [0.0; 3];
        }
        let mut sum = [0f64; 3];
        for i in self.iter() {
            for (s, v) in sum.iter_mut().zip(i) {
                *s += v as f64;
            }
        }
        let n = self.keys.len() as f64;
        sum.map(|s| ((s / n + 0.5) * f64::from(voxel_m)) as f32)
    }

    /// Whether this set has a voxel within one voxel (26-neighbourhood or itself) of `i`.
    pub fn has_near(&self, i: VoxelIndex) -> bool {
        let [x, y, z] = i;
        for dx in -1..=1 {
            for dy in -1..=1 {
                let (Some(lo), Some(hi)) =
                    (pack([x + dx, y + dy, z - 1]), pack([x + dx, y + dy, z + 1]))
                else {
                    continue;
                };
                let at = self.keys.partition_point(|&k| k < lo);
                if self.keys.get(at).is_some_and(|&k| k <= hi) {
                    return true;
                }
            }
        }
        false
    }

    /// Fraction of this set's voxels that lie within one voxel of `other` (whose bounds are
    /// given so that voxels far from it cost one comparison).
    pub fn overlap_fraction(&self, other: &VoxelSet, other_bounds: &VoxelBounds) -> f32 {
        if self.is_empty() || other.is_empty() {
            return 0.0;
        }
        let hits = self
            .iter()
            .filter(|&i| other_bounds.contains_with_margin(i, 1) && other.has_near(i))
            .count();
        hits as f32 / self.keys.len() as f32
    }

    /// Adds `other`, then keeps at most `cap` voxels: those with the smallest mixed hash.
    /// That is a uniform sample, and a stable one: the kept set is the same whatever order
    /// views were merged in, so a long-observed object neither drifts nor loses its first
    /// views.
    pub fn union_capped(&mut self, other: &VoxelSet, cap: usize) {
        let mut merged = Vec::with_capacity(self.keys.len() + other.keys.len());
        let (mut a, mut b) = (self.keys.iter().peekable(), other.keys.iter().peekable());
        loop {
            let next = match (a.peek(), b.peek()) {
                (Some(&&x), Some(&&y)) => {
                    if x <= y {
                        a.next();
                        if x == y {
                            b.next();
                        }
                        x
                    } else {
                        b.next();
                        y
                    }
                }
                (Some(&&x), None) => {
                    a.next();
                    x
                }
                (None, Some(&&y)) => {
                    b.next();
                    y
                }
                (None, None) => break,
            };
            merged.push(next);
        }
        if merged.len() > cap {
            let mut order: Vec<(u64, u64)> = merged.iter().map(|&k| (mix(k), k)).collect();
            if cap == 0 {
                merged.clear();
            } else {
                order.select_nth_unstable(cap - 1);
                order.truncate(cap);
                merged = order.into_iter().map(|(_, k)| k).collect();
                merged.sort_unstable();
            }
        }
        self.keys = merged;
    }
}

/// The points of the largest cluster, where points in the same or neighbouring `eps_m`
/// cells are connected: a cheap stand-in for DBSCAN that drops mask bleed onto distant
/// surfaces. Empty when that cluster has fewer than `min_points` points. Ties go to the
/// cluster whose first cell sorts first, so the choice is deterministic.
pub(crate) fn largest_cluster(
    points: &[Point3<f32>],
    eps_m: f32,
    min_points: usize,
) -> Vec<Point3<f32>> {
    let mut cells: Vec<(u64, usize)> = points
        .iter()
        .enumerate()
        .filter_map(|(i, p)| index_of(p, eps_m).and_then(pack).map(|k| (k, i)))
        .collect();
    cells.sort_unstable();
    let mut unique: Vec<u64> = cells.iter().map(|c| c.0).collect();
    unique.dedup();
    let mut sets = DisjointSets::new(unique.len());
    for (ci, &key) in unique.iter().enumerate() {
        let [x, y, z] = unpack(key);
        for dx in -1..=1 {
            for dy in -1..=1 {
                for dz in -1..=1 {
                    if (dx, dy, dz) <= (0, 0, 0) {
                        continue;
                    }
                    let Some(nk) = pack([x + dx, y + dy, z + dz]) else {
                        continue;
                    };
                    if let Ok(cj) = unique.binary_search(&nk) {
                        sets.union(ci, cj);
                    }
                }
            }
        }
    }
    let mut counts = vec![0usize; unique.len()];
    let mut cell_of_point = Vec::with_capacity(cells.len());
    for &(key, pi) in &cells {
        if let Ok(ci) = unique.binary_search(&key) {
            let root = sets.find(ci);
            if let Some(c) = counts.get_mut(root) {
                *c += 1;
            }
            cell_of_point.push((pi, root));
        }
    }
    // Roots are cell indices; iterating them in order makes the tie-break the first cell.
    let Some((best_root, &best_count)) = counts.iter().enumerate().rev().max_by_key(|(_, c)| **c)
    else {
        return Vec::new();
    };
    if best_count < min_points.max(1) {
        return Vec::new();
    }
    let mut keep: Vec<usize> = cell_of_point
        .iter()
        .filter(|(_, root)| *root == best_root)
        .map(|(pi, _)| *pi)
        .collect();
    keep.sort_unstable();
    keep.iter()
        .filter_map(|&i| points.get(i).copied())
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn p(x: f32, y: f32, z: f32) -> Point3<f32> {
        Point3::new(x, y, z)
    }

    #[test]
    fn pack_round_trips_negative_and_positive() {
        for i in [[0, 0, 0], [-5, 7, -1], [1 << 19, -(1 << 19), 3]] {
            assert_eq!(unpack(pack(i).unwrap()), i);
        }
        assert_eq!(pack([1 << 21, 0, 0]), None);
        assert!(index_of(&p(f32::NAN, 0.0, 0.0), 0.025).is_none());
    }

    #[test]
    fn near_test_covers_the_26_neighbourhood_only() {
        let set = VoxelSet::from_points(&[p(0.01, 0.01, 0.01)], 0.025);
        assert!(set.has_near([0, 0, 0]));
        assert!(set.has_near([1, -1, 1]));
        assert!(!set.has_near([2, 0, 0]));
        assert!(!set.has_near([0, 0, 2]));
        let other = VoxelSet::from_points(&[p(0.04, 0.0, 0.0), p(0.2, 0.0, 0.0)], 0.025);
        let b = set.bounds().unwrap();
        assert_eq!(other.overlap_fraction(&set, &b), 0.5);
    }

    #[test]
    fn capped_union_is_order_independent() {
        let a: Vec<_> = (0..300).map(|i| p(i as f32 * 0.03, 0.0, 0.0)).collect();
        let b: Vec<_> = (0..300).map(|i| p(0.0, i as f32 * 0.03, 0.5)).collect();
        let (sa, sb) = (
            VoxelSet::from_points(&a, 0.025),
            VoxelSet::from_points(&b, 0.025),
        );
        let mut ab = sa.clone();
        ab.union_capped(&sb, 200);
        let mut ba = sb.clone();
        ba.union_capped(&sa, 200);
        assert_eq!(ab, ba);
        assert_eq!(ab.len(), 200);
        // Both views survive in about equal shares.
        let from_a = ab.iter().filter(|i| i[2] == 0).count();
        assert!((70..130).contains(&from_a), "{from_a}");
    }

    #[test]
    fn cluster_filter_drops_distant_bleed() {
        let mut pts: Vec<_> = (0..200)
            .map(|i| p(1.0 + (i % 20) as f32 * 0.02, (i / 20) as f32 * 0.02, 0.5))
            .collect();
        pts.extend((0..30).map(|i| p(3.0 + i as f32 * 0.02, 0.0, 0.5)));
        let kept = largest_cluster(&pts, 0.1, 10);
        assert_eq!(kept.len(), 200);
        assert!(kept.iter().all(|q| q.x < 2.0));
        assert!(largest_cluster(&pts[..5], 0.1, 10).is_empty());
    }
}
