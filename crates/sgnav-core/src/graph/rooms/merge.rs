//! Room clean-up after the seeds are grown: regions that touch along more than a door is
//! wide are one room cut by furniture and merge; regions too small to be rooms join the
//! neighbour they share the longest boundary with.

use super::Pad;
use crate::graph::config::RoomConfig;
use std::collections::BTreeMap;

/// Maps each region label (index) to its final label: 0 for dropped, else the root region.
/// Regions touching along more than `merge_contact_m` merge; then regions smaller than a room
/// join the neighbour they share the longest boundary with, smallest first.
pub(super) fn merge_regions(
    label: &Pad<u32>,
    regions: u32,
    cfg: &RoomConfig,
    cell_m: f32,
) -> Vec<u32> {
    let n = regions as usize + 1;
    let mut area = vec![0usize; n];
    // Cells of region `a` with a 4-neighbour in region `b`, per ordered pair. The contact of two
    // regions is the smaller of their two counts: about the boundary's length in cells whatever
    // its shape. Counting neighbouring pairs instead would count a staircase boundary (fronts
    // meeting on a diagonal across a doorway) twice, and a 0.8 m door would pass for 1.6 m.
    let mut sides: BTreeMap<(u32, u32), usize> = BTreeMap::new();
    for (_, _, i) in label.interior() {
        let a = label.get(i);
        if a == 0 {
            continue;
        }
        if let Some(slot) = area.get_mut(a as usize) {
            *slot += 1;
        }
        let mut seen = [0u32; 4];
        for (k, j) in label.four(i).into_iter().enumerate() {
            let b = label.get(j);
            if b > 0 && b != a && !seen[..k].contains(&b) {
                *sides.entry((a, b)).or_default() += 1;
            }
            if let Some(slot) = seen.get_mut(k) {
                *slot = b;
            }
        }
    }
    let mut contact: BTreeMap<(u32, u32), usize> = BTreeMap::new();
    for (&(a, b), &count) in &sides {
        if a < b {
            let other = sides.get(&(b, a)).copied().unwrap_or(0);
            contact.insert((a, b), count.min(other));
        }
    }
    let mut parent: Vec<u32> = (0..n as u32).collect();
    fn root(parent: &[u32], mut i: u32) -> u32 {
        while let Some(&p) = parent.get(i as usize) {
            if p == i {
                break;
            }
            i = p;
        }
        i
    }
    // Unions keep the smaller label as root, merging areas and contacts into it.
    let unite = |parent: &mut Vec<u32>,
                 area: &mut Vec<usize>,
                 contact: &mut BTreeMap<(u32, u32), usize>,
                 a: u32,
                 b: u32| {
        let (ra, rb) = (root(parent, a), root(parent, b));
        if ra == rb {
            return;
        }
        let (keep, gone) = (ra.min(rb), ra.max(rb));
        if let Some(slot) = parent.get_mut(gone as usize) {
            *slot = keep;
        }
        let moved = area.get(gone as usize).copied().unwrap_or(0);
        if let Some(slot) = area.get_mut(keep as usize) {
            *slot += moved;
        }
        let old: Vec<((u32, u32), usize)> = contact
            .iter()
            .filter(|((p, q), _)| *p == gone || *q == gone)
            .map(|(k, v)| (*k, *v))
            .collect();
        for ((p, q), v) in old {
            contact.remove(&(p, q));
            let other = if p == gone { q } else { p };
            if other != keep {
                *contact
                    .entry((keep.min(other), keep.max(other)))
                    .or_default() += v;
            }
        }
        contact.remove(&(keep.min(gone), keep.max(gone)));
    };
    let wide = (cfg.merge_contact_m / cell_m).ceil() as usize;
    loop {
        let next = contact.iter().find(|(_, v)| **v > wide).map(|(k, _)| *k);
        let Some((a, b)) = next else { break };
        unite(&mut parent, &mut area, &mut contact, a, b);
    }
    let min_cells = (cfg.min_room_area_m2 / (cell_m * cell_m)).ceil() as usize;
    let mut dropped = vec![false; n];
    loop {
        let small = (1..n as u32)
            .filter(|&r| root(&parent, r) == r && !dropped.get(r as usize).copied().unwrap_or(true))
            .filter(|&r| area.get(r as usize).copied().unwrap_or(0) < min_cells)
            .min_by_key(|&r| (area.get(r as usize).copied().unwrap_or(0), r));
        let Some(r) = small else { break };
        let best = contact
            .iter()
            .filter(|((p, q), _)| *p == r || *q == r)
            .map(|((p, q), v)| (*v, if *p == r { *q } else { *p }))
            .max_by(|a, b| a.0.cmp(&b.0).then(b.1.cmp(&a.1)));
        match best {
            Some((_, other)) => unite(&mut parent, &mut area, &mut contact, r, other),
            None => {
                if let Some(slot) = dropped.get_mut(r as usize) {
                    *slot = true;
                }
            }
        }
    }
    (0..n as u32)
        .map(|i| {
            if i == 0 {
                return 0;
            }
            let r = root(&parent, i);
            if dropped.get(r as usize).copied().unwrap_or(true) {
                0
            } else {
                r
            }
        })
        .collect()
}
