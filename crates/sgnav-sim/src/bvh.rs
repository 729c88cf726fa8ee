//! Bounding-volume hierarchy over boxes rotated about z, for the ray caster.
//!
//! A few hundred boxes per house make brute force cost ~300 slab tests per ray; the hierarchy
//! (binned surface-area heuristic, children stored side by side, near child first, pruning by the
//! best hit so far) brings that to a few dozen. Everything is f32 because that is the precision
//! of the depth image. Ties between boxes hit at exactly the same distance are broken by the
//! box's input index, so the hierarchy returns exactly what brute force returns.

use super::scene::OrientedBox;

/// A box in the form the ray test wants: yaw as cosine and sine, instance id attached.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BoxPrim {
    pub center: [f32; 3],
    pub half: [f32; 3],
    pub cos_yaw: f32,
    pub sin_yaw: f32,
    /// Instance id reported on a hit (0 for walls).
    pub id: u32,
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ray {
    pub origin: [f32; 3],
    /// Need not be unit length: `t` is measured in multiples of it.
    pub dir: [f32; 3],
    inv_dir: [f32; 3],
}

impl Ray {
    pub fn new(origin: [f32; 3], dir: [f32; 3]) -> Self {
        Self {
            origin,
            dir,
            inv_dir: dir.map(|d| 1.0 / d),
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Hit {
    pub t: f32,
    pub id: u32,
    /// Index of the box in the slice the hierarchy was built from.
    pub prim: u32,
}

#[derive(Debug, Clone, Copy)]
struct Aabb {
    lo: [f32; 3],
    hi: [f32; 3],
}

impl Aabb {
    const EMPTY: Aabb = Aabb {
        lo: [f32::INFINITY; 3],
        hi: [f32::NEG_INFINITY; 3],
    };

    fn grow(&mut self, o: &Aabb) {
        for k in 0..3 {
            self.lo[k] = self.lo[k].min(o.lo[k]);
            self.hi[k] = self.hi[k].max(o.hi[k]);
        }
    }

    fn grow_point(&mut self, p: [f32; 3]) {
        for (k, v) in p.iter().enumerate() {
            self.lo[k] = self.lo[k].min(*v);
            self.hi[k] = self.hi[k].max(*v);
        }
    }

    fn half_area(&self) -> f32 {
        let d: [f32; 3] = std::array::from_fn(|k| (self.hi[k] - self.lo[k]).max(0.0));
        d[0] * d[1] + d[1] * d[2] + d[2] * d[0]
    }

    fn center(&self) -> [f32; 3] {
        std::array::from_fn(|k| 0.5 * (self.lo[k] + self.hi[k]))
    }

    /// Entry distance if the ray meets the box within `[t_min, t_max]`.
    #[inline]
    fn entry(&self, ray: &Ray, t_min: f32, t_max: f32) -> Option<f32> {
        let mut tn = t_min;
        let mut tf = t_max;
        for k in 0..3 {
            let t1 = (self.lo[k] - ray.origin[k]) * ray.inv_dir[k];
            let t2 = (self.hi[k] - ray.origin[k]) * ray.inv_dir[k];
            tn = tn.max(t1.min(t2));
            tf = tf.min(t1.max(t2));
        }
        (tn <= tf).then_some(tn)
    }
}

impl BoxPrim {
    /// Boxes turned by a multiple of 90° (every wall, most furniture) become axis-aligned with
    /// swapped extents, because the axis-aligned ray test needs no rotation and no division.
    pub fn from_box(b: &OrientedBox, id: u32) -> Self {
        let quarter = std::f64::consts::FRAC_PI_2;
        let turns = (b.yaw_rad / quarter).round();
        let mut half = b.half_extents_m.map(|v| v as f32);
        let (mut s, mut c) = b.yaw_rad.sin_cos();
        if (b.yaw_rad - turns * quarter).abs() < 1e-6 {
            if turns.rem_euclid(2.0) == 1.0 {
                half.swap(0, 1);
            }
            (s, c) = (0.0, 1.0);
        }
        Self {
            center: b.center_m.map(|v| v as f32),
            half,
            cos_yaw: c as f32,
            sin_yaw: s as f32,
            id,
        }
    }

    /// World-axis bounds `(lo, hi)` of the rotated box.
    pub fn bounds(&self) -> ([f32; 3], [f32; 3]) {
        let b = self.aabb();
        (b.lo, b.hi)
    }

    fn aabb(&self) -> Aabb {
        let ex = (self.cos_yaw * self.half[0]).abs() + (self.sin_yaw * self.half[1]).abs();
        let ey = (self.sin_yaw * self.half[0]).abs() + (self.cos_yaw * self.half[1]).abs();
        let e = [ex, ey, self.half[2]];
        Aabb {
            lo: std::array::from_fn(|k| self.center[k] - e[k]),
            hi: std::array::from_fn(|k| self.center[k] + e[k]),
        }
    }

    /// First crossing of the box surface within `[t_min, t_max]`, in the box's own frame. A ray
    /// starting inside reports where it leaves, so a camera inside furniture sees its inside.
    #[inline]
    pub fn intersect(&self, ray: &Ray, t_min: f32, t_max: f32) -> Option<f32> {
        let d = [
            ray.origin[0] - self.center[0],
            ray.origin[1] - self.center[1],
            ray.origin[2] - self.center[2],
        ];
        let (local, inv) = if self.sin_yaw == 0.0 && self.cos_yaw == 1.0 {
            (d, ray.inv_dir)
        } else {
            let (c, s) = (self.cos_yaw, self.sin_yaw);
            let dir = [
                c * ray.dir[0] + s * ray.dir[1],
                -s * ray.dir[0] + c * ray.dir[1],
                ray.dir[2],
            ];
            (
                [c * d[0] + s * d[1], -s * d[0] + c * d[1], d[2]],
                [1.0 / dir[0], 1.0 / dir[1], ray.inv_dir[2]],
            )
        };
        let mut tn = f32::NEG_INFINITY;
        let mut tf = f32::INFINITY;
        for k in 0..3 {
            let t1 = (-self.half[k] - local[k]) * inv[k];
            let t2 = (self.half[k] - local[k]) * inv[k];
            tn = tn.max(t1.min(t2));
            tf = tf.min(t1.max(t2));
        }
        if tn > tf || tf < t_min {
            return None;
        }
        let t = if tn >= t_min { tn } else { tf };
        (t <= t_max).then_some(t)
    }
}

/// Whether `(t, prim)` beats the best hit so far; the index breaks exact ties deterministically.
#[inline]
fn better(t: f32, prim: u32, best: &Option<Hit>) -> bool {
    match best {
        None => true,
        Some(b) => t < b.t || (t == b.t && prim < b.prim),
    }
}

/// Reference answer: every box tested.
pub fn intersect_brute_force(prims: &[BoxPrim], ray: &Ray, t_min: f32, t_max: f32) -> Option<Hit> {
    let mut best = None;
    for (i, p) in prims.iter().enumerate() {
        if let Some(t) = p.intersect(ray, t_min, t_max)
            && better(t, i as u32, &best)
        {
            best = Some(Hit {
                t,
                id: p.id,
                prim: i as u32,
            });
        }
    }
    best
}

#[derive(Debug, Clone, Copy)]
struct Node {
    bounds: Aabb,
    /// Leaf: first primitive; inner: index of the left child (the right one follows it).
    start: u32,
    /// Primitives in a leaf, 0 for an inner node.
    count: u32,
}

#[derive(Debug, Clone)]
pub struct Bvh {
    nodes: Vec<Node>,
    prims: Vec<BoxPrim>,
    /// Input index of each entry of `prims`.
    input_index: Vec<u32>,
}

const BINS: usize = 12;
const MAX_LEAF: usize = 4;
/// Traversal stack; a SAH tree over thousands of boxes is far shallower than this.
const STACK: usize = 64;

impl Bvh {
    pub fn build(prims: &[BoxPrim]) -> Self {
        let boxes: Vec<Aabb> = prims.iter().map(BoxPrim::aabb).collect();
        let mut order: Vec<u32> = (0..prims.len() as u32).collect();
        let mut nodes = vec![Node {
            bounds: Aabb::EMPTY,
            start: 0,
            count: 0,
        }];
        if !prims.is_empty() {
            build_node(&mut nodes, 0, &boxes, &mut order, 0, 0);
        }
        Self {
            nodes,
            prims: order.iter().map(|&i| prims[i as usize]).collect(),
            input_index: order,
        }
    }

    pub fn len(&self) -> usize {
        self.prims.len()
    }

    pub fn is_empty(&self) -> bool {
        self.prims.is_empty()
    }

    pub fn node_count(&self) -> usize {
        self.nodes.len()
    }

    /// Nearest box crossing within `[t_min, t_max]`.
    pub fn intersect(&self, ray: &Ray, t_min: f32, t_max: f32) -> Option<Hit> {
        if self.prims.is_empty() {
            return None;
        }
        let mut best: Option<Hit> = None;
        let mut limit = t_max;
        let mut stack = [0u32; STACK];
        let mut top = 0usize;
        let mut node = 0usize;
        self.nodes[0].bounds.entry(ray, t_min, limit)?;
        loop {
            let n = &self.nodes[node];
            if n.count > 0 {
                for i in n.start..n.start + n.count {
                    let p = &self.prims[i as usize];
                    let input = self.input_index[i as usize];
                    if let Some(t) = p.intersect(ray, t_min, limit)
                        && better(t, input, &best)
                    {
                        best = Some(Hit {
                            t,
                            id: p.id,
                            prim: input,
                        });
                        limit = t;
                    }
                }
            } else {
                let (l, r) = (n.start as usize, n.start as usize + 1);
                let tl = self.nodes[l].bounds.entry(ray, t_min, limit);
                let tr = self.nodes[r].bounds.entry(ray, t_min, limit);
                match (tl, tr) {
                    (Some(a), Some(b)) => {
                        let (near, far) = if a <= b { (l, r) } else { (r, l) };
                        if top < STACK {
                            stack[top] = far as u32;
                            top += 1;
                        }
                        node = near;
                        continue;
                    }
                    (Some(_), None) => {
                        node = l;
                        continue;
                    }
                    (None, Some(_)) => {
                        node = r;
                        continue;
                    }
                    (None, None) => {}
                }
            }
            // Pop the next subtree that can still hold something nearer than the best hit.
            loop {
                if top == 0 {
                    return best;
                }
                top -= 1;
                let candidate = stack[top] as usize;
                if self.nodes[candidate]
                    .bounds
                    .entry(ray, t_min, limit)
                    .is_some()
                {
                    node = candidate;
                    break;
                }
            }
        }
    }
}

/// Fills `nodes[index]` for the boxes in `order`, which start at `first` in the final primitive
/// array, splitting by binned SAH on the widest centroid axis.
fn build_node(
    nodes: &mut Vec<Node>,
    index: usize,
    boxes: &[Aabb],
    order: &mut [u32],
    first: usize,
    depth: usize,
) {
    let mut bounds = Aabb::EMPTY;
    let mut centroids = Aabb::EMPTY;
    for &i in order.iter() {
        bounds.grow(&boxes[i as usize]);
        centroids.grow_point(boxes[i as usize].center());
    }
    let leaf = Node {
        bounds,
        start: first as u32,
        count: order.len() as u32,
    };
    // Depth is capped so the fixed traversal stack can never overflow.
    if order.len() <= MAX_LEAF || depth + 2 >= STACK {
        nodes[index] = leaf;
        return;
    }
    let extent: [f32; 3] = std::array::from_fn(|k| centroids.hi[k] - centroids.lo[k]);
    let axis = (0..3)
        .max_by(|&a, &b| extent[a].total_cmp(&extent[b]))
        .unwrap_or(0);
    // When all centroids coincide any balanced split is as good as another.
    let mid = if extent[axis] <= 1e-6 {
        order.len() / 2
    } else {
        match sah_split(boxes, order, axis, &centroids, &bounds) {
            Some(m) => m,
            None => {
                nodes[index] = leaf;
                return;
            }
        }
    };
    let left = nodes.len();
    let placeholder = Node {
        bounds: Aabb::EMPTY,
        start: 0,
        count: 0,
    };
    nodes.push(placeholder);
    nodes.push(placeholder);
    nodes[index] = Node {
        bounds,
        start: left as u32,
        count: 0,
    };
    let (lo, hi) = order.split_at_mut(mid);
    build_node(nodes, left, boxes, lo, first, depth + 1);
    build_node(nodes, left + 1, boxes, hi, first + mid, depth + 1);
}

/// Partitions `order` at the cheapest of the bin boundaries and returns the split point, or None
/// when keeping everything in one leaf is cheaper.
fn sah_split(
    boxes: &[Aabb],
    order: &mut [u32],
    axis: usize,
    centroids: &Aabb,
    bounds: &Aabb,
) -> Option<usize> {
    let lo = centroids.lo[axis];
    let scale = BINS as f32 / (centroids.hi[axis] - lo);
    let bin_of = |i: u32| -> usize {
        let c = boxes[i as usize].center()[axis];
        (((c - lo) * scale) as usize).min(BINS - 1)
    };
    let mut bin_bounds = [Aabb::EMPTY; BINS];
    let mut bin_count = [0usize; BINS];
    for &i in order.iter() {
        let b = bin_of(i);
        bin_bounds[b].grow(&boxes[i as usize]);
        bin_count[b] += 1;
    }
    let mut best: Option<(f32, usize)> = None;
    for split in 1..BINS {
        let (mut left, mut right) = (Aabb::EMPTY, Aabb::EMPTY);
        let (mut nl, mut nr) = (0, 0);
        for b in 0..split {
            left.grow(&bin_bounds[b]);
            nl += bin_count[b];
        }
        for b in split..BINS {
            right.grow(&bin_bounds[b]);
            nr += bin_count[b];
        }
        if nl == 0 || nr == 0 {
            continue;
        }
        let cost = left.half_area() * nl as f32 + right.half_area() * nr as f32;
        if best.is_none_or(|(c, _)| cost < c) {
            best = Some((cost, split));
        }
    }
    let (cost, split) = best?;
    // Traversing costs about one box test; a leaf costs one test per box.
    let leaf_cost = bounds.half_area() * order.len() as f32;
    if order.len() <= 2 * MAX_LEAF && cost + bounds.half_area() >= leaf_cost {
        return None;
    }
    let mut mid = 0;
    for j in 0..order.len() {
        if bin_of(order[j]) < split {
            order.swap(mid, j);
            mid += 1;
        }
    }
    Some(mid)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn random_boxes(rng: &mut ChaCha8Rng, n: usize) -> Vec<BoxPrim> {
        (0..n)
            .map(|i| {
                let yaw: f64 = if i % 3 == 0 {
                    0.0
                } else {
                    rng.gen_range(-3.0..3.0)
                };
                BoxPrim::from_box(
                    &OrientedBox {
                        center_m: [
                            rng.gen_range(0.0..15.0),
                            rng.gen_range(0.0..12.0),
                            rng.gen_range(0.0..2.0),
                        ],
                        half_extents_m: [
                            rng.gen_range(0.05..1.5),
                            rng.gen_range(0.05..1.0),
                            rng.gen_range(0.05..1.0),
                        ],
                        yaw_rad: yaw,
                    },
                    i as u32 + 1,
                )
            })
            .collect()
    }

    #[test]
    fn bvh_equals_brute_force_on_random_rays() {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let prims = random_boxes(&mut rng, 300);
        let bvh = Bvh::build(&prims);
        assert!(bvh.node_count() > 1);
        let mut hits = 0;
        for _ in 0..10_000 {
            let origin = [
                rng.gen_range(-1.0..16.0),
                rng.gen_range(-1.0..13.0),
                rng.gen_range(0.0..2.5),
            ];
            let mut dir = [
                rng.gen_range(-1.0..1.0),
                rng.gen_range(-1.0..1.0),
                rng.gen_range(-0.5..0.5),
            ];
            if rng.gen_bool(0.1) {
                dir[rng.gen_range(0..3)] = 0.0;
            }
            let ray = Ray::new(origin, dir);
            let a = bvh.intersect(&ray, 0.0, 20.0);
            let b = intersect_brute_force(&prims, &ray, 0.0, 20.0);
            assert_eq!(a, b, "ray {ray:?}");
            hits += a.is_some() as usize;
        }
        assert!(hits > 3000, "the test should exercise hits, got {hits}");
    }

    #[test]
    fn rotated_box_hit_distance() {
        // A 2 x 2 box rotated 45° about z, centred 5 m ahead: its corner points at the ray.
        let b = BoxPrim::from_box(
            &OrientedBox {
                center_m: [5.0, 0.0, 0.0],
                half_extents_m: [1.0, 1.0, 1.0],
                yaw_rad: std::f64::consts::FRAC_PI_4,
            },
            1,
        );
        let t = b
            .intersect(&Ray::new([0.0, 0.0, 0.0], [1.0, 0.0, 0.0]), 0.0, 100.0)
            .unwrap();
        assert!((t - (5.0 - std::f32::consts::SQRT_2)).abs() < 1e-5);
        // Just past the corner sideways misses.
        assert!(
            b.intersect(&Ray::new([0.0, 1.5, 0.0], [1.0, 0.0, 0.0]), 0.0, 100.0)
                .is_none()
        );
    }

    #[test]
    fn empty_and_degenerate_sets() {
        let ray = Ray::new([0.0; 3], [1.0, 0.0, 0.0]);
        assert!(Bvh::build(&[]).intersect(&ray, 0.0, 10.0).is_none());
        let same = vec![
            BoxPrim::from_box(
                &OrientedBox {
                    center_m: [3.0, 0.0, 0.0],
                    half_extents_m: [0.5; 3],
                    yaw_rad: 0.0,
                },
                9,
            );
            20
        ];
        let hit = Bvh::build(&same).intersect(&ray, 0.0, 10.0).unwrap();
        assert_eq!((hit.t, hit.prim), (2.5, 0));
    }
}
