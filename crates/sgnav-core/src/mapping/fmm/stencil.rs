//! The local update both marches share: the arrival time at a cell from its accepted
//! neighbours, the better of the axis-aligned and the 45-degree-rotated first-order stencil.

use super::{BLOCKED_T, DistanceField};

impl DistanceField {
    /// The three cells of row `i - 1 ..= i + 1` around `i` (`i` being the middle one), or
    /// "blocked" past the buffer's ends; one bounds check instead of three.
    #[inline]
    fn row3(&self, mid: usize) -> [f32; 3] {
        mid.checked_sub(1)
            .and_then(|lo| self.t_m.get(lo..lo + 3))
            .and_then(|s| <[f32; 3]>::try_from(s).ok())
            .unwrap_or([BLOCKED_T; 3])
    }

    /// Arrival time at local cell `j` from its accepted neighbours: the better of the
    /// axis-aligned stencil and the 45-degree-rotated one. The rotated stencil makes diagonal
    /// directions as exact as axis-aligned ones, which first-order FMM alone gets up to 20 %
    /// wrong. A diagonal neighbour does not count when both cells between it and `j` are
    /// blocked: the front must not leak through a diagonal wall.
    ///
    /// Returns infinity without solving when no stencil can beat `current` (the cell's
    /// pending value): each stencil's result is at least its smaller input plus
    /// spacing / sqrt 2, and the square roots are the solver's most expensive part.
    #[inline(always)]
    pub(super) fn solve_at(&self, j: usize, h: f32, current: f32) -> f32 {
        let s = self.stride;
        let [sw, so, se] = self.row3(j.wrapping_sub(s));
        let [w, _, e] = self.row3(j);
        let [nw, n, ne] = self.row3(j + s);
        let a = min_f32(w, e);
        let b = min_f32(n, so);
        // Unset cells (f32::MAX) never compare equal to BLOCKED_T, so only walls close a
        // diagonal; both tests are plain selects on values already loaded.
        let open = |d: f32, o1: f32, o2: f32| {
            if o1 == BLOCKED_T && o2 == BLOCKED_T {
                BLOCKED_T
            } else {
                d
            }
        };
        let d1 = min_f32(open(ne, e, n), open(sw, w, so));
        let d2 = min_f32(open(se, e, so), open(nw, w, n));
        let bound = min_f32(
            min_f32(a, b) + h * std::f32::consts::FRAC_1_SQRT_2,
            min_f32(d1, d2) + h,
        );
        if bound >= current {
            return f32::INFINITY;
        }
        let axis = upwind(a, b, h);
        let diag = upwind(d1, d2, h * std::f32::consts::SQRT_2);
        min_f32(axis, diag)
    }
}

/// First-order upwind solution of `|grad T| = 1` from the best known neighbour per axis,
/// `h` being the neighbour spacing. Written without branches: whether the two-sided update
/// applies is data-dependent and mispredicted often enough to dominate the solver.
#[inline]
fn upwind(a: f32, b: f32, h: f32) -> f32 {
    let lo = min_f32(a, b);
    let hi = if a < b { b } else { a };
    let d = hi - lo;
    // With hi unset or blocked, d is huge or infinite (NaN when both are infinite), the
    // comparison below fails and the one-sided value is chosen; the clamp only keeps the
    // unused branch finite.
    let two_sided = 0.5 * (lo + hi + (2.0 * h * h - d * d).max(0.0).sqrt());
    let one_sided = lo + h;
    if d < h { two_sided } else { one_sided }
}

/// `f32::min` without its NaN handling: distances here are never NaN.
#[inline]
pub(super) fn min_f32(a: f32, b: f32) -> f32 {
    if a < b { a } else { b }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mapping::fmm::UNSET_T;

    #[test]
    fn upwind_picks_one_or_two_sided() {
        let h = 1.0;
        // Equal neighbours: the two-sided update, a + h / sqrt 2.
        let t = upwind(2.0, 2.0, h);
        assert!((t - (2.0 + std::f32::consts::FRAC_1_SQRT_2)).abs() < 1e-6);
        // Far apart: one-sided.
        assert_eq!(upwind(2.0, 5.0, h), 3.0);
        // Unset and blocked neighbours never take part.
        assert_eq!(upwind(2.0, UNSET_T, h), 3.0);
        assert_eq!(upwind(BLOCKED_T, 2.0, h), 3.0);
        assert_eq!(upwind(BLOCKED_T, BLOCKED_T, h), BLOCKED_T);
    }
}
