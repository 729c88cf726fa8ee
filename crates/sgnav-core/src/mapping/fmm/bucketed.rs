//! The planner's march ([`FmmWorkspace::compute_bucketed`]): cells accepted from a bucket
//! queue, with out-of-order acceptances inside a bucket repaired. It exists because the heap
//! of the reference march is most of that march's time on the full grid.
//!
//! Within a bucket cells pop first in first out, so a cell can be accepted before an
//! orthogonal neighbour of the same bucket with a smaller value; heap order would have used
//! that neighbour in its solve. When the neighbour is accepted, it re-solves the cell, and if
//! the value drops (by more than [`REOPEN_TOLERANCE_CELLS`]) the cell takes the new value and
//! is queued again to propagate it. Values only decrease, so the repairs end, and they stay
//! local (a few dozen on the bench grid's 135k cells). Diagonal neighbours are not repaired,
//! as the reference does not re-solve them either: repairing them measured no closer to the
//! reference and cost 70 times the repairs. What remains is the order dependence the module
//! documentation bounds.

use super::{FmmWorkspace, MarchStats, UNSET_T};
use crate::mapping::bucket_queue::BucketQueue;

/// A repair must lower a value by more than this (in cells) to be propagated: smaller drops
/// are float rounding between equivalent stencils and would only cascade.
const REOPEN_TOLERANCE_CELLS: f32 = 1e-4;

impl FmmWorkspace {
    /// Files `cell` under `t_m` as its pending value.
    #[inline]
    pub(super) fn push_trial(&mut self, cell: usize, t_m: f32) {
        push_trial(&mut self.trial_m, &mut self.queue, cell, t_m);
    }

    /// Queues the source and the exact seeds around it.
    pub(super) fn seed_bucketed(&mut self, src: usize, source_cell: (usize, usize)) {
        push_trial(&mut self.trial_m, &mut self.queue, src, 0.0);
        for (j, t) in self.field.near_source_seeds(source_cell) {
            push_trial(&mut self.trial_m, &mut self.queue, j, t);
        }
    }

    /// Pops entries until the queue is empty or past `max_m`. An entry counts when its cell
    /// still has a pending value (accepting it clears that, so duplicates and entries left in
    /// later buckets by a decrease are skipped). Like the reference march, an accepted cell
    /// solves only its four orthogonal neighbours.
    pub(super) fn march_bucketed(&mut self, max_m: f32) -> MarchStats {
        let mut stats = MarchStats::default();
        let h = self.field.geometry.cell_m;
        let tolerance = REOPEN_TOLERANCE_CELLS * h;
        let s = self.field.stride as isize;
        let offsets = [-1, 1, -s, s];
        while let Some(i) = self.queue.pop() {
            let Some(trial) = self.trial_m.get_mut(i) else {
                continue;
            };
            let t_i = *trial;
            if !t_i.is_finite() {
                continue;
            }
            *trial = f32::INFINITY;
            if t_i > max_m {
                if self.queue.current_floor_m() > max_m {
                    break;
                }
                continue;
            }
            let Some(t) = self.field.t_m.get_mut(i) else {
                continue;
            };
            if *t < UNSET_T {
                stats.reopened += 1;
            } else {
                stats.accepted += 1;
            }
            *t = t_i;
            for off in offsets {
                // Queued cells are interior, so neighbours stay inside the padded buffer.
                let j = i.wrapping_add_signed(off);
                let Some(&t_j) = self.field.t_m.get(j) else {
                    continue;
                };
                if t_j == UNSET_T {
                    let current = self.trial_m.get(j).copied().unwrap_or(0.0);
                    let t_new = self.field.solve_at(j, h, current);
                    if t_new < current {
                        self.push_trial(j, t_new);
                    }
                } else if t_j > t_i && t_j.is_finite() {
                    self.repair(j, t_j, h, tolerance);
                }
            }
        }
        stats
    }

    /// `j` was accepted before a smaller neighbour: re-solves it with that neighbour in its
    /// stencil and, if its value drops, queues it again to propagate the drop.
    #[inline]
    fn repair(&mut self, j: usize, t_j: f32, h: f32, tolerance: f32) {
        let t_new = self.field.solve_at(j, h, t_j - tolerance);
        if t_new < t_j - tolerance {
            if let Some(t) = self.field.t_m.get_mut(j) {
                *t = t_new;
            }
            self.push_trial(j, t_new);
        }
    }
}

/// Files `cell` under `t_m` unless it already has a smaller pending value; split from the
/// workspace so seeding can read the field while it pushes.
#[inline]
fn push_trial(trial_m: &mut [f32], queue: &mut BucketQueue, cell: usize, t_m: f32) {
    if let Some(trial) = trial_m.get_mut(cell)
        && t_m < *trial
    {
        *trial = t_m;
        queue.push(cell, t_m);
    }
}
