//! A monotone bucket queue (Dial's buckets on a ring) for the planner's fast marching: cells
//! are filed by `floor(value / width)` and popped bucket by bucket, first in first out within
//! a bucket. Pushing and popping are O(1), against O(log n) sifts of a heap.
//!
//! It stores cell indices only. The caller keeps the values, so an entry whose cell was
//! accepted already, or whose value was lowered into an earlier bucket (filed again there),
//! is simply skipped when popped.

#[derive(Debug, Clone, Default)]
pub(crate) struct BucketQueue {
    /// The ring; its length is a power of two.
    buckets: Vec<Vec<u32>>,
    /// `1 / width`.
    inv_width: f32,
    /// Absolute number of the bucket being popped.
    current: usize,
    /// Read position in the current bucket.
    cursor: usize,
    /// Entries pushed and not popped yet.
    pending: usize,
}

impl BucketQueue {
    /// Empties the queue for buckets `width_m` wide, values never more than `span_m` ahead of
    /// the current bucket (that bounds the ring). Keeps the buckets' capacity, so a queue
    /// reused for equal work allocates nothing.
    pub(crate) fn reset(&mut self, width_m: f32, span_m: f32) {
        let ok = width_m.is_finite() && width_m > 0.0 && span_m.is_finite() && span_m >= 0.0;
        let (width_m, span_m) = if ok { (width_m, span_m) } else { (1.0, 1.0) };
        // Two more than the span: the current bucket, and rounding at the far end.
        let needed = ((span_m / width_m).ceil() as usize).saturating_add(2);
        let len = needed.clamp(2, 1 << 16).next_power_of_two();
        if self.buckets.len() != len {
            self.buckets.resize_with(len, Vec::new);
        }
        for b in &mut self.buckets {
            b.clear();
        }
        self.inv_width = 1.0 / width_m;
        self.current = 0;
        self.cursor = 0;
        self.pending = 0;
    }

    /// Files `cell` under value `t_m` (non-negative). Values below the current bucket go into
    /// the current one, and values past the ring into its last bucket: with the span given to
    /// [`BucketQueue::reset`] respected, neither happens.
    #[inline]
    pub(crate) fn push(&mut self, cell: usize, t_m: f32) {
        let len = self.buckets.len();
        if len == 0 {
            return;
        }
        // `as` saturates: negative values and NaN give 0, huge ones usize::MAX.
        let b = ((t_m * self.inv_width) as usize).clamp(self.current, self.current + len - 1);
        if let Some(bucket) = self.buckets.get_mut(b & (len - 1)) {
            bucket.push(cell as u32);
            self.pending += 1;
        }
    }

    /// The next entry: the current bucket's entries in the order they were pushed (including
    /// those pushed while it is popped), then the next bucket's. `None` when empty.
    #[inline]
    pub(crate) fn pop(&mut self) -> Option<usize> {
        let len = self.buckets.len();
        while self.pending > 0 {
            let bucket = self.buckets.get_mut(self.current & (len - 1))?;
            if let Some(&cell) = bucket.get(self.cursor) {
                self.cursor += 1;
                self.pending -= 1;
                return Some(cell as usize);
            }
            bucket.clear();
            self.current += 1;
            self.cursor = 0;
        }
        None
    }

    /// Lower edge of the current bucket.
    #[inline]
    pub(crate) fn current_floor_m(&self) -> f32 {
        self.current as f32 / self.inv_width
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pops_by_bucket_then_fifo() {
        let mut q = BucketQueue::default();
        q.reset(1.0, 4.0);
        for (cell, t) in [(1, 2.5), (2, 0.2), (3, 2.1), (4, 0.9), (5, 3.9)] {
            q.push(cell, t);
        }
        assert_eq!(q.pop(), Some(2));
        assert_eq!(q.pop(), Some(4));
        // Pushed into the current bucket while it is popped: comes next, in order.
        q.push(6, 0.1);
        assert_eq!(q.pop(), Some(6));
        assert_eq!(q.pop(), Some(1));
        assert!((q.current_floor_m() - 2.0).abs() < 1e-6);
        assert_eq!(q.pop(), Some(3));
        // A value past the ring lands in its last bucket instead of wrapping around.
        q.push(7, 100.0);
        assert_eq!(q.pop(), Some(5));
        assert_eq!(q.pop(), Some(7));
        assert_eq!(q.pop(), None);
        // Reset keeps nothing.
        q.push(8, 50.0);
        q.reset(0.5, 2.0);
        assert_eq!(q.pop(), None);
    }
}
