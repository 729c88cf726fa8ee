//! The FMM narrow band: a 4-ary min-heap of trial cells with decrease-key.
//!
//! Decrease-key instead of re-pushing matters because a trial cell's value is lowered several
//! times before it is accepted; with lazy deletion (std's `BinaryHeap`) the solver popped about
//! three entries per accepted cell and ran twice as long.

/// Children per heap node: a shallower heap costs fewer slot updates per pop, and picking the
/// least of four keys compiles to branch-free code.
const ARITY: usize = 4;

/// Marks a cell that is not in the band.
const NONE: u32 = u32::MAX;

#[derive(Debug, Clone, Default)]
pub(crate) struct NarrowBand {
    /// Heap of `(distance bits << 32) | cell`: non-negative finite `f32` bits order like the
    /// values, so sifting compares plain integers.
    keys: Vec<u64>,
    /// Heap slot of each cell, or `NONE`.
    slot: Vec<u32>,
}

#[inline]
fn key(t_m: f32, cell: usize) -> u64 {
    (u64::from(t_m.to_bits()) << 32) | (cell as u64 & 0xFFFF_FFFF)
}

#[inline]
fn cell_of(key: u64) -> usize {
    (key & 0xFFFF_FFFF) as usize
}

impl NarrowBand {
    /// Empties the band for `cells` cells (indices must stay below `u32::MAX`).
    pub(crate) fn reset(&mut self, cells: usize) {
        self.keys.clear();
        self.slot.clear();
        self.slot.resize(cells, NONE);
    }

    /// Current trial value of `cell`, if it is in the band.
    #[inline]
    pub(crate) fn value(&self, cell: usize) -> Option<f32> {
        let s = *self.slot.get(cell)?;
        if s == NONE {
            return None;
        }
        self.keys
            .get(s as usize)
            .map(|&k| f32::from_bits((k >> 32) as u32))
    }

    /// Inserts `cell` at `t_m`, or lowers its value; never raises it. `t_m` must be a
    /// non-negative finite distance.
    #[inline]
    pub(crate) fn push_or_decrease(&mut self, cell: usize, t_m: f32) {
        let Some(&s) = self.slot.get(cell) else {
            return;
        };
        let k = key(t_m, cell);
        let at = if s == NONE {
            self.keys.push(k);
            self.keys.len() - 1
        } else {
            match self.keys.get_mut(s as usize) {
                Some(old) if k < *old => *old = k,
                _ => return,
            }
            s as usize
        };
        self.sift_up(at);
    }

    /// Removes and returns the cell with the smallest value.
    #[inline]
    pub(crate) fn pop(&mut self) -> Option<(usize, f32)> {
        let last = self.keys.pop()?;
        let top = match self.keys.first_mut() {
            Some(first) => std::mem::replace(first, last),
            None => last,
        };
        if let Some(s) = self.slot.get_mut(cell_of(top)) {
            *s = NONE;
        }
        if !self.keys.is_empty() {
            self.set_slot(0);
            self.sift_down(0);
        }
        Some((cell_of(top), f32::from_bits((top >> 32) as u32)))
    }

    #[inline]
    fn set_slot(&mut self, at: usize) {
        if let Some(&k) = self.keys.get(at)
            && let Some(s) = self.slot.get_mut(cell_of(k))
        {
            *s = at as u32;
        }
    }

    fn sift_up(&mut self, mut at: usize) {
        let Some(&k) = self.keys.get(at) else {
            return;
        };
        while at > 0 {
            let parent = (at - 1) / ARITY;
            let Some(&pk) = self.keys.get(parent) else {
                break;
            };
            if pk <= k {
                break;
            }
            if let Some(slot) = self.keys.get_mut(at) {
                *slot = pk;
            }
            self.set_slot(at);
            at = parent;
        }
        if let Some(slot) = self.keys.get_mut(at) {
            *slot = k;
        }
        self.set_slot(at);
    }

    /// Moves the hole at `at` down along smallest children to a leaf, then sifts the displaced
    /// key up from there: the element moved to the root is usually large, so this saves the
    /// unpredictable "stop here?" comparison on the way down.
    fn sift_down(&mut self, mut at: usize) {
        let Some(&k) = self.keys.get(at) else {
            return;
        };
        let n = self.keys.len();
        loop {
            let first = ARITY * at + 1;
            if first >= n {
                break;
            }
            let end = (first + ARITY).min(n);
            let Some(children) = self.keys.get(first..end) else {
                break;
            };
            let mut child = first;
            let mut ck = u64::MAX;
            for (c, &key) in (first..end).zip(children) {
                if key < ck {
                    ck = key;
                    child = c;
                }
            }
            if let Some(slot) = self.keys.get_mut(at) {
                *slot = ck;
            }
            self.set_slot(at);
            at = child;
        }
        if let Some(slot) = self.keys.get_mut(at) {
            *slot = k;
        }
        self.sift_up(at);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn pops_in_order_with_decrease_key() {
        let mut band = NarrowBand::default();
        band.reset(1000);
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let mut best = vec![f32::INFINITY; 1000];
        for _ in 0..5000 {
            let c = rng.gen_range(0..1000);
            let t = rng.gen_range(0.0f32..100.0);
            band.push_or_decrease(c, t);
            best[c] = best[c].min(t);
        }
        for (c, &b) in best.iter().enumerate() {
            assert_eq!(band.value(c), b.is_finite().then_some(b));
        }
        let mut last = -1.0;
        let mut seen = 0;
        while let Some((c, t)) = band.pop() {
            assert!(t >= last);
            assert_eq!(t, best[c]);
            assert_eq!(band.value(c), None);
            last = t;
            seen += 1;
        }
        assert_eq!(seen, best.iter().filter(|b| b.is_finite()).count());
    }
}
