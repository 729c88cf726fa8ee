//! Group nodes: related objects that belong together ("bed + nightstand", a dining table and
//! its chairs).
//!
//! The paper registers a group for two connected objects whose categories are related (by
//! its dictionary) and iterates until no object can join. Here "connected" is an object edge
//! between them, or, before any edge exists, boxes within `proximity_m` in the floor plane and
//! rooms not known to differ (the authors' code groups objects within about 0.5 m in one
//! room). The closure is a union-find over those links, so A–B and B–C make one group of
//! three even when A and C are unrelated.

use std::collections::BTreeMap;

use super::config::GroupConfig;
use super::edges::EdgeStore;
use super::geometry::{Aabb, BoxMath};
use super::objects::ObjectStore;
use super::union_find::DisjointSets;
use super::vocab::Vocabulary;

#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub(crate) struct Group {
    pub id: u32,
    /// Sorted object ids, at least two.
    pub members: Vec<u32>,
    pub label: String,
}

pub(crate) fn node_id(id: u32) -> String {
    format!("grp-{id}")
}

/// Member sets of all groups, each sorted, in order of their smallest member.
pub(crate) fn group_members(
    objects: &ObjectStore,
    edges: &EdgeStore,
    room_of: &BTreeMap<u32, u32>,
    vocab: &Vocabulary,
    cfg: &GroupConfig,
) -> Vec<Vec<u32>> {
    let ids: Vec<u32> = objects.confirmed().map(|t| t.id).collect();
    let index: BTreeMap<u32, usize> = ids.iter().enumerate().map(|(i, &id)| (id, i)).collect();
    let mut sets = DisjointSets::new(ids.len());
    let related = |a: u32, b: u32| match (objects.get(a), objects.get(b)) {
        (Some(x), Some(y)) => vocab.related(&x.label, &y.label),
        _ => false,
    };
    let mut link = |a: u32, b: u32| {
        if let (Some(&i), Some(&j)) = (index.get(&a), index.get(&b)) {
            sets.union(i, j);
        }
    };
    for e in edges.edges() {
        if related(e.source, e.target) {
            link(e.source, e.target);
        }
    }
    for t in objects.confirmed() {
        let here = Aabb {
            min: t.aabb_min_m,
            max: t.aabb_max_m,
        };
        for other in objects.near(t.aabb_min_m, t.aabb_max_m, cfg.proximity_m) {
            if other <= t.id || edges.has_edge(t.id, other) {
                continue;
            }
            let Some(o) = objects.get(other).filter(|o| o.confirmed) else {
                continue;
            };
            let rooms_differ = matches!(
                (room_of.get(&t.id), room_of.get(&other)),
                (Some(a), Some(b)) if a != b
            );
            let there = Aabb {
                min: o.aabb_min_m,
                max: o.aabb_max_m,
            };
            if !rooms_differ
                && here.footprint_gap_m(&there, BoxMath::USED.gap) <= cfg.proximity_m
                && related(t.id, other)
            {
                link(t.id, other);
            }
        }
    }
    let mut by_root: BTreeMap<usize, Vec<u32>> = BTreeMap::new();
    for (i, &id) in ids.iter().enumerate() {
        by_root.entry(sets.find(i)).or_default().push(id);
    }
    let mut groups: Vec<Vec<u32>> = by_root.into_values().filter(|m| m.len() >= 2).collect();
    for g in &mut groups {
        g.sort_unstable();
    }
    groups.sort();
    groups
}

/// Gives each member set an id: the id of the previous group it shares most members with
/// (each id once, largest overlap first), else a fresh one; so a group keeps its id while
/// objects join it.
pub(crate) fn assign_ids(
    members: Vec<Vec<u32>>,
    previous: &[Group],
    next_id: &mut u32,
    label_of: impl Fn(u32) -> Option<String>,
) -> Vec<Group> {
    let mut ranked: Vec<(usize, usize, u32)> = Vec::new();
    for (i, m) in members.iter().enumerate() {
        for p in previous {
            let shared = m
                .iter()
                .filter(|id| p.members.binary_search(id).is_ok())
                .count();
            if shared > 0 {
                ranked.push((shared, i, p.id));
            }
        }
    }
    ranked.sort_by(|a, b| b.0.cmp(&a.0).then(a.1.cmp(&b.1)).then(a.2.cmp(&b.2)));
    let mut ids: Vec<Option<u32>> = vec![None; members.len()];
    let mut used: Vec<u32> = Vec::new();
    for (_, i, pid) in ranked {
        if ids.get(i).is_some_and(Option::is_none) && !used.contains(&pid) {
            if let Some(slot) = ids.get_mut(i) {
                *slot = Some(pid);
            }
            used.push(pid);
        }
    }
    let mut out: Vec<Group> = members
        .into_iter()
        .zip(ids)
        .map(|(members, id)| {
            let id = id.unwrap_or_else(|| {
                let id = *next_id;
                *next_id = next_id.saturating_add(1);
                id
            });
            let label = group_label(&members, &label_of);
            Group { id, members, label }
        })
        .collect();
    out.sort_by_key(|g| g.id);
    out
}

/// Distinct member labels, most frequent first, joined: "chair + dining table".
fn group_label(members: &[u32], label_of: &impl Fn(u32) -> Option<String>) -> String {
    let mut counts: BTreeMap<String, usize> = BTreeMap::new();
    for &m in members {
        if let Some(l) = label_of(m) {
            *counts.entry(l).or_default() += 1;
        }
    }
    let mut labels: Vec<(String, usize)> = counts.into_iter().collect();
    labels.sort_by(|a, b| b.1.cmp(&a.1).then(a.0.cmp(&b.0)));
    labels
        .into_iter()
        .map(|(l, _)| l)
        .collect::<Vec<_>>()
        .join(" + ")
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::graph::config::ObjectConfig;
    use crate::graph::objects::tests::box_points;

    fn store(objs: &[(&str, [f32; 3], [f32; 3])]) -> ObjectStore {
        let cfg = ObjectConfig::default();
        let mut s = ObjectStore::new(&cfg);
        for (label, lo, hi) in objs {
            s.seed_confirmed(label, 0.9, &box_points(*lo, *hi), &[1, 2], 2, &cfg)
                .unwrap();
        }
        s
    }

    #[test]
    fn groups_close_transitively() {
        // sofa – table and table – chair are related; sofa – chair is not.
        let s = store(&[
            ("sofa", [0.0, 0.0, 0.0], [2.0, 0.9, 0.8]),
            ("table", [0.0, 1.2, 0.0], [1.0, 1.8, 0.45]),
            ("chair", [1.3, 1.2, 0.0], [1.8, 1.7, 0.9]),
            ("toilet", [6.0, 0.0, 0.0], [6.5, 0.7, 0.8]),
        ]);
        let vocab = Vocabulary::builtin().unwrap();
        let members = group_members(
            &s,
            &EdgeStore::default(),
            &BTreeMap::new(),
            &vocab,
            &GroupConfig::default(),
        );
        assert_eq!(members, vec![vec![1, 2, 3]]);
        let mut next = 1;
        let groups = assign_ids(members, &[], &mut next, |id| {
            s.get(id).map(|t| t.label.clone())
        });
        assert_eq!(groups[0].label, "chair + sofa + table");
        assert_eq!(groups[0].id, 1);
    }

    #[test]
    fn rooms_and_distance_separate_groups() {
        let s = store(&[
            ("bed", [0.0, 0.0, 0.0], [2.0, 1.6, 0.6]),
            ("nightstand", [2.1, 0.0, 0.0], [2.6, 0.5, 0.6]),
            ("nightstand", [3.5, 0.0, 0.0], [4.0, 0.5, 0.6]),
        ]);
        let vocab = Vocabulary::builtin().unwrap();
        let cfg = GroupConfig::default();
        let none = BTreeMap::new();
        assert_eq!(
            group_members(&s, &EdgeStore::default(), &none, &vocab, &cfg),
            vec![vec![1, 2]]
        );
        let split: BTreeMap<u32, u32> = [(1, 1), (2, 2), (3, 1)].into_iter().collect();
        assert!(group_members(&s, &EdgeStore::default(), &split, &vocab, &cfg).is_empty());
    }

    #[test]
    fn ids_follow_the_largest_overlap() {
        let prev = vec![
            Group {
                id: 4,
                members: vec![1, 2],
                label: String::new(),
            },
            Group {
                id: 9,
                members: vec![5, 6, 7],
                label: String::new(),
            },
        ];
        let mut next = 10;
        let out = assign_ids(
            vec![vec![1, 2, 3], vec![5, 6], vec![8, 11]],
            &prev,
            &mut next,
            |_| None,
        );
        let ids: Vec<(u32, Vec<u32>)> = out.into_iter().map(|g| (g.id, g.members)).collect();
        assert_eq!(
            ids,
            vec![(4, vec![1, 2, 3]), (9, vec![5, 6]), (10, vec![8, 11])]
        );
        assert_eq!(next, 11);
    }
}
