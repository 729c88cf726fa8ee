//! A coarse 2D hash of object footprints, so that associating a detection or finding an
//! object's neighbours looks at a handful of objects instead of all of them.

use std::collections::BTreeMap;

/// Inclusive range of hash cells `[x0, x1] x [y0, y1]`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub(crate) struct CellSpan {
    x0: i32,
    y0: i32,
    x1: i32,
    y1: i32,
}

impl CellSpan {
    fn cells(self) -> impl Iterator<Item = (i32, i32)> {
        (self.y0..=self.y1).flat_map(move |y| (self.x0..=self.x1).map(move |x| (x, y)))
    }
}

#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub(crate) struct SpatialHash {
    cell_m: f32,
    /// Largest span per axis, so that a corrupt box cannot make one insert touch millions
    /// of cells; boxes wider than that are indexed by their clamped span around the centre.
    max_span_cells: i32,
    cells: BTreeMap<(i32, i32), Vec<u32>>,
}

impl SpatialHash {
    pub fn new(cell_m: f32, max_extent_m: f32) -> Self {
        let max_span_cells = ((max_extent_m / cell_m).ceil() as i32).clamp(1, 64) + 1;
        Self {
            cell_m,
            max_span_cells,
            cells: BTreeMap::new(),
        }
    }

    /// Cells covered by the footprint `[min, max]` (world xy, metres).
    pub fn span(&self, min: [f32; 2], max: [f32; 2]) -> Option<CellSpan> {
        let to_cell = |v: f32| {
            let c = (v / self.cell_m).floor();
            (c.is_finite() && c.abs() < 1.0e8).then_some(c as i32)
        };
        let (x0, y0, x1, y1) = (
            to_cell(min[0])?,
            to_cell(min[1])?,
            to_cell(max[0])?,
            to_cell(max[1])?,
        );
        let clamp = |lo: i32, hi: i32| {
            if hi < lo {
                (hi, lo)
            } else if hi - lo > self.max_span_cells {
                let mid = lo + (hi - lo) / 2;
                (mid - self.max_span_cells / 2, mid + self.max_span_cells / 2)
            } else {
                (lo, hi)
            }
        };
        let (x0, x1) = clamp(x0, x1);
        let (y0, y1) = clamp(y0, y1);
        Some(CellSpan { x0, y0, x1, y1 })
    }

    pub fn insert(&mut self, id: u32, span: CellSpan) {
        for cell in span.cells() {
            let ids = self.cells.entry(cell).or_default();
            if let Err(at) = ids.binary_search(&id) {
                ids.insert(at, id);
            }
        }
    }

    pub fn remove(&mut self, id: u32, span: CellSpan) {
        for cell in span.cells() {
            if let Some(ids) = self.cells.get_mut(&cell) {
                if let Ok(at) = ids.binary_search(&id) {
                    ids.remove(at);
                }
                if ids.is_empty() {
                    self.cells.remove(&cell);
                }
            }
        }
    }

    /// Ids whose cells meet the footprint, sorted and unique.
    pub fn query(&self, min: [f32; 2], max: [f32; 2]) -> Vec<u32> {
        let Some(span) = self.span(min, max) else {
            return Vec::new();
        };
        let mut out: Vec<u32> = span
            .cells()
            .filter_map(|c| self.cells.get(&c))
            .flatten()
            .copied()
            .collect();
        out.sort_unstable();
        out.dedup();
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn insert_query_remove() {
        let mut h = SpatialHash::new(1.0, 6.0);
        let a = h.span([0.2, 0.2], [0.8, 0.8]).unwrap();
        let b = h.span([3.5, -1.5], [4.5, -0.5]).unwrap();
        h.insert(7, a);
        h.insert(3, b);
        assert_eq!(h.query([0.0, -1.0], [5.0, 1.0]), vec![3, 7]);
        assert_eq!(h.query([1.5, 1.5], [2.0, 2.0]), Vec::<u32>::new());
        h.remove(7, a);
        assert_eq!(h.query([0.0, 0.0], [1.0, 1.0]), Vec::<u32>::new());
        assert!(h.span([f32::NAN, 0.0], [1.0, 1.0]).is_none());
        let huge = h.span([-1.0e6, 0.0], [1.0e6, 0.0]).unwrap();
        assert!(huge.cells().count() < 100);
    }
}
