//! Disjoint sets over `0..n` (path halving; the smaller index becomes the root, so roots are
//! deterministic): object groups and voxel clusters both close relations with it.

#[derive(Debug, Clone, PartialEq, Eq)]
pub(crate) struct DisjointSets {
    parent: Vec<usize>,
}

impl DisjointSets {
    pub fn new(n: usize) -> Self {
        Self {
            parent: (0..n).collect(),
        }
    }

    /// The root of `i`'s set (`i` itself when out of range).
    pub fn find(&mut self, mut i: usize) -> usize {
        while let Some(&p) = self.parent.get(i) {
            if p == i {
                break;
            }
            let grand = self.parent.get(p).copied().unwrap_or(p);
            if let Some(slot) = self.parent.get_mut(i) {
                *slot = grand;
            }
            i = p;
        }
        i
    }

    pub fn union(&mut self, a: usize, b: usize) {
        let (ra, rb) = (self.find(a), self.find(b));
        let (lo, hi) = (ra.min(rb), ra.max(rb));
        if let Some(slot) = self.parent.get_mut(hi) {
            *slot = lo;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn joins_transitively_with_the_smallest_root() {
        let mut s = DisjointSets::new(6);
        s.union(4, 2);
        s.union(2, 5);
        s.union(0, 1);
        assert_eq!(s.find(5), 2);
        assert_eq!(s.find(4), 2);
        assert_eq!(s.find(1), 0);
        assert_eq!(s.find(3), 3);
        s.union(5, 1);
        assert!((0..6).filter(|&i| i != 3).all(|i| s.find(i) == 0));
        assert_eq!(s.find(99), 99, "out of range is its own set");
    }
}
