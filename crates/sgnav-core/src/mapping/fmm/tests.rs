//! Tests of `fmm`.

use super::*;
use crate::mapping::grid::{Cell, GridSpec};
use std::cmp::Reverse;
use std::collections::BinaryHeap;

fn heap_key(t: f32, index: usize) -> u64 {
    (u64::from(t.to_bits()) << 32) | index as u64
}

fn open_mask(n: usize) -> Vec<bool> {
    vec![true; n * n]
}

fn euclid(a: (usize, usize), b: (usize, usize)) -> f32 {
    let dx = a.0 as f32 - b.0 as f32;
    let dy = a.1 as f32 - b.1 as f32;
    (dx * dx + dy * dy).sqrt()
}

/// 8-connected Dijkstra on the same mask, diagonal moves only between traversable
/// orthogonal neighbours (no corner cutting), in cells.
fn dijkstra8(data: &[bool], n: usize, src: (usize, usize)) -> Vec<f32> {
    let mut dist = vec![f32::INFINITY; n * n];
    let mut heap = BinaryHeap::new();
    dist[src.1 * n + src.0] = 0.0;
    heap.push(Reverse(heap_key(0.0, src.1 * n + src.0)));
    let free = |x: i64, y: i64| {
        x >= 0
            && y >= 0
            && (x as usize) < n
            && (y as usize) < n
            && data[y as usize * n + x as usize]
    };
    while let Some(Reverse(k)) = heap.pop() {
        let i = (k & 0xFFFF_FFFF) as usize;
        let d = f32::from_bits((k >> 32) as u32);
        if d > dist[i] {
            continue;
        }
        let (x, y) = ((i % n) as i64, (i / n) as i64);
        for dy in -1i64..=1 {
            for dx in -1i64..=1 {
                if (dx, dy) == (0, 0) || !free(x + dx, y + dy) {
                    continue;
                }
                if dx != 0 && dy != 0 && !(free(x + dx, y) && free(x, y + dy)) {
                    continue;
                }
                let step = if dx != 0 && dy != 0 {
                    std::f32::consts::SQRT_2
                } else {
                    1.0
                };
                let j = (y + dy) as usize * n + (x + dx) as usize;
                if d + step < dist[j] {
                    dist[j] = d + step;
                    heap.push(Reverse(heap_key(d + step, j)));
                }
            }
        }
    }
    dist
}

#[test]
fn open_space_matches_euclidean() {
    let n = 101;
    let data = open_mask(n);
    let mask = BoolMask::new(n, n, 1.0, [0.0, 0.0], &data).unwrap();
    let src = (50, 50);
    let field = DistanceField::compute(&mask, src, None).unwrap();
    let mut worst = 0.0f32;
    for iy in 0..n {
        for ix in 0..n {
            let e = euclid(src, (ix, iy));
            let t = field.distance_m(ix, iy).unwrap();
            if e > 10.0 {
                worst = worst.max((t - e).abs() / e);
            }
        }
    }
    assert!(worst < 0.03, "worst relative error {worst}");
}

#[test]
fn bounded_by_dijkstra_and_euclidean() {
    let n = 80;
    let mut data = open_mask(n);
    // A few blocks and an L-shaped wall.
    for (x0, y0, x1, y1) in [
        (20, 10, 25, 40),
        (40, 30, 70, 33),
        (10, 55, 50, 58),
        (55, 5, 58, 25),
    ] {
        for y in y0..y1 {
            for x in x0..x1 {
                data[y * n + x] = false;
            }
        }
    }
    let mask = BoolMask::new(n, n, 0.1, [0.0, 0.0], &data).unwrap();
    let src = (5, 5);
    let field = DistanceField::compute(&mask, src, None).unwrap();
    let dij = dijkstra8(&data, n, src);
    for iy in 0..n {
        for ix in 0..n {
            let d = dij[iy * n + ix];
            match field.distance_m(ix, iy) {
                Some(t) => {
                    let t_cells = t / 0.1;
                    assert!(
                        t_cells <= d + 1e-3,
                        "({ix},{iy}) fmm {t_cells} > dijkstra {d}"
                    );
                    assert!(
                        t_cells >= euclid(src, (ix, iy)) - 1e-3,
                        "({ix},{iy}) below euclidean"
                    );
                }
                None => assert!(!d.is_finite() || !data[iy * n + ix]),
            }
        }
    }
}

#[test]
fn wall_with_gap_is_geodesic() {
    let n = 120;
    let mut data = open_mask(n);
    // Vertical wall at x = 60 with a gap at y in [88, 92).
    for y in 0..n {
        if !(88..92).contains(&y) {
            data[y * n + 60] = false;
            data[y * n + 61] = false;
        }
    }
    let mask = BoolMask::new(n, n, 0.05, [0.0, 0.0], &data).unwrap();
    let src = (30, 40);
    let field = DistanceField::compute(&mask, src, None).unwrap();
    let gap = [60.5f32, 89.5];
    for t in [(90usize, 40usize), (100, 20), (75, 60)] {
        let leg = |a: [f32; 2], b: [f32; 2]| ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt();
        let analytic = leg([src.0 as f32, src.1 as f32], gap) + leg(gap, [t.0 as f32, t.1 as f32]);
        let got = field.distance_m(t.0, t.1).unwrap() / 0.05;
        assert!(
            ((got - analytic) / analytic).abs() < 0.05,
            "{t:?}: {got} vs {analytic}"
        );
    }
}

#[test]
fn unreachable_and_capped_cells_are_none() {
    let n = 40;
    let mut data = open_mask(n);
    // A closed box around (30, 30).
    for i in 25..36 {
        data[25 * n + i] = false;
        data[35 * n + i] = false;
        data[i * n + 25] = false;
        data[i * n + 35] = false;
    }
    let mask = BoolMask::new(n, n, 1.0, [0.0, 0.0], &data).unwrap();
    let field = DistanceField::compute(&mask, (5, 5), None).unwrap();
    assert_eq!(field.distance_m(30, 30), None);
    assert_eq!(field.distance_m(25, 30), None);
    assert_eq!(field.distance_m(40, 0), None);
    assert_eq!(field.distance_m(5, 5), Some(0.0));
    let capped = DistanceField::compute(&mask, (5, 5), Some(10.0)).unwrap();
    assert!(capped.distance_m(10, 5).is_some());
    assert_eq!(capped.distance_m(20, 5), None);
    assert!(DistanceField::compute(&mask, (40, 0), None).is_err());
}

#[test]
fn grid_mask_restricts_to_explored_box_and_reuses_workspace() {
    let mut grid = OccupancyGrid::new(GridSpec::default(), [0.0, 0.0]).unwrap();
    for iy in 390..420 {
        for ix in 380..430 {
            grid.set(ix, iy, Cell::Free);
        }
    }
    let mut ws = FmmWorkspace::new();
    let field = ws.compute(&grid, (400, 400), None).unwrap();
    let r = field.region();
    assert_eq!((r.x0, r.y0, r.x1, r.y1), (379, 389, 431, 421));
    // 10 cells along x at 5 cm.
    let d = field.distance_m(410, 400).unwrap();
    assert!((d - 0.5).abs() < 1e-4, "{d}");
    // Free cells at the edge of the patch are reached; the unknown beyond is not.
    assert!(field.distance_m(380, 400).is_some());
    assert_eq!(field.distance_m(379, 400), None);
    // Second call with a source outside the explored box still works.
    let field = ws.compute(&grid, (10, 10), None).unwrap();
    assert_eq!(field.distance_m(10, 10), Some(0.0));
    assert_eq!(field.distance_m(400, 400), None);
}
