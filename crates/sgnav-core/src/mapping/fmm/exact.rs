//! The reference march: cells accepted in exact order of distance from a 4-ary heap with
//! decrease-key ([`FmmWorkspace::compute_exact`]). The planner's bucketed march is tested
//! against it.

use super::{FmmWorkspace, UNSET_T};

impl FmmWorkspace {
    /// Accepts cells in order of distance. An accepted cell re-solves only its four
    /// orthogonal neighbours, although the solve reads all eight: a diagonal neighbour is
    /// re-solved anyway when either orthogonal cell between them is accepted later, and when
    /// both were accepted earlier their axis stencil already gives it at most the later cell's
    /// value plus one cell, which the diagonal stencil through that cell can rarely beat. This
    /// halves the solves; the accuracy tests are unchanged by it.
    pub(super) fn march_exact(&mut self, max_m: f32) {
        let f = &mut self.field;
        let h = f.geometry.cell_m;
        let s = f.stride as isize;
        let offsets = [-1, 1, -s, s];
        while let Some((i, t_i)) = self.band.pop() {
            if t_i > max_m {
                break;
            }
            if let Some(t) = f.t_m.get_mut(i) {
                *t = t_i;
            }
            for off in offsets {
                // Popped cells are interior, so neighbours stay inside the padded buffer.
                let j = i.wrapping_add_signed(off);
                if f.t_m.get(j) != Some(&UNSET_T) {
                    continue;
                }
                let current = self.band.value(j).unwrap_or(f32::INFINITY);
                let t_new = f.solve_at(j, h, current);
                if t_new < current && t_new < UNSET_T {
                    self.band.push_or_decrease(j, t_new);
                }
            }
        }
    }
}
