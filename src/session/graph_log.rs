//! Every version of one session's scene graph in bounded memory: the oldest version kept
//! in full (the base), then per later version only what changed (nodes added or updated,
//! nodes removed, edges added or changed, edges removed), and the newest in full. Any
//! version from the base on is rebuilt exactly by applying the changes up to it.
//!
//! The changes held are capped (`history.graph_changes`, counted in nodes and edges);
//! beyond the cap the oldest change set is folded into the base, so the oldest versions
//! stop being reachable first. A rebuilt version lists nodes and edges in the order the
//! version had (a change records the order where applying it would not give it).

use sgnav_client::wire::{EdgeKind, GraphEdge, GraphNode, SceneGraph};
use std::collections::{HashMap, HashSet, VecDeque};
use std::sync::Arc;

/// What identifies an edge across versions (source, target, kind, relation); its range
/// and provenance may change.
type EdgeKey = (String, String, u8, String);

fn key(e: &GraphEdge) -> EdgeKey {
    let kind = match e.kind {
        EdgeKind::Affiliation => 0,
        EdgeKind::Spatial => 1,
        EdgeKind::Functional => 2,
    };
    (e.source.clone(), e.target.clone(), kind, e.relation.clone())
}

/// The change from one version to the next.
#[derive(Debug, Clone, PartialEq)]
struct Delta {
    version: u64,
    nodes: Vec<GraphNode>,
    removed_nodes: Vec<String>,
    edges: Vec<GraphEdge>,
    removed_edges: Vec<EdgeKey>,
    /// The new version's node ids in its order, kept only where applying the change keeps
    /// nodes in an order the new version does not have (a view may list a node that
    /// appeared later ahead of older ones).
    node_order: Option<Vec<String>>,
    /// The same for edges.
    edge_order: Option<Vec<EdgeKey>>,
}

/// `new_ids` when the order that applying a change produces (the ids of `old_ids` still
/// present, in their order, then the new ones in `new_ids`' order) differs from it.
fn order_if_changed<K: Clone + Eq + std::hash::Hash>(
    old_ids: &[K],
    new_ids: &[K],
) -> Option<Vec<K>> {
    let now: HashSet<&K> = new_ids.iter().collect();
    let before: HashSet<&K> = old_ids.iter().collect();
    let applied = old_ids
        .iter()
        .filter(|k| now.contains(k))
        .chain(new_ids.iter().filter(|k| !before.contains(k)));
    (!applied.eq(new_ids.iter())).then(|| new_ids.to_vec())
}

/// Puts `items` in the order of `order` (every item's key is in it).
fn reorder<T, K: Eq + std::hash::Hash>(items: &mut [T], order: &[K], key_of: impl Fn(&T) -> K) {
    let rank: HashMap<&K, usize> = order.iter().enumerate().map(|(i, k)| (k, i)).collect();
    items.sort_by_cached_key(|t| rank.get(&key_of(t)).copied().unwrap_or(usize::MAX));
}

impl Delta {
    fn between(old: &SceneGraph, new: &SceneGraph) -> Self {
        let before: HashMap<&str, &GraphNode> =
            old.nodes.iter().map(|n| (n.id.as_str(), n)).collect();
        let now: HashSet<&str> = new.nodes.iter().map(|n| n.id.as_str()).collect();
        let edges_before: HashMap<EdgeKey, &GraphEdge> =
            old.edges.iter().map(|e| (key(e), e)).collect();
        let edges_now: HashSet<EdgeKey> = new.edges.iter().map(key).collect();
        let old_ids: Vec<String> = old.nodes.iter().map(|n| n.id.clone()).collect();
        let new_ids: Vec<String> = new.nodes.iter().map(|n| n.id.clone()).collect();
        let old_keys: Vec<EdgeKey> = old.edges.iter().map(key).collect();
        let new_keys: Vec<EdgeKey> = new.edges.iter().map(key).collect();
        Self {
            version: new.version,
            node_order: order_if_changed(&old_ids, &new_ids),
            edge_order: order_if_changed(&old_keys, &new_keys),
            nodes: new
                .nodes
                .iter()
                .filter(|n| before.get(n.id.as_str()) != Some(n))
                .cloned()
                .collect(),
            removed_nodes: old
                .nodes
                .iter()
                .filter(|n| !now.contains(n.id.as_str()))
                .map(|n| n.id.clone())
                .collect(),
            edges: new
                .edges
                .iter()
                .filter(|e| edges_before.get(&key(e)) != Some(e))
                .cloned()
                .collect(),
            removed_edges: old
                .edges
                .iter()
                .map(key)
                .filter(|k| !edges_now.contains(k))
                .collect(),
        }
    }

    /// Nodes and edges this change holds (what the cap counts), at least 1.
    fn items(&self) -> usize {
        1 + self.nodes.len()
            + self.removed_nodes.len()
            + self.edges.len()
            + self.removed_edges.len()
            + self.node_order.as_ref().map_or(0, Vec::len)
            + self.edge_order.as_ref().map_or(0, Vec::len)
    }

    fn apply(&self, g: &mut SceneGraph) {
        g.version = self.version;
        if !self.removed_nodes.is_empty() {
            let gone: HashSet<&str> = self.removed_nodes.iter().map(String::as_str).collect();
            g.nodes.retain(|n| !gone.contains(n.id.as_str()));
        }
        let at: HashMap<String, usize> = g
            .nodes
            .iter()
            .enumerate()
            .map(|(i, n)| (n.id.clone(), i))
            .collect();
        for n in &self.nodes {
            match at.get(&n.id).and_then(|&i| g.nodes.get_mut(i)) {
                Some(slot) => *slot = n.clone(),
                None => g.nodes.push(n.clone()),
            }
        }
        if !self.removed_edges.is_empty() {
            let gone: HashSet<&EdgeKey> = self.removed_edges.iter().collect();
            g.edges.retain(|e| !gone.contains(&key(e)));
        }
        let at: HashMap<EdgeKey, usize> = g
            .edges
            .iter()
            .enumerate()
            .map(|(i, e)| (key(e), i))
            .collect();
        for e in &self.edges {
            match at.get(&key(e)).and_then(|&i| g.edges.get_mut(i)) {
                Some(slot) => *slot = e.clone(),
                None => g.edges.push(e.clone()),
            }
        }
        if let Some(order) = &self.node_order {
            reorder(&mut g.nodes, order, |n| n.id.clone());
        }
        if let Some(order) = &self.edge_order {
            reorder(&mut g.edges, order, key);
        }
    }
}

/// One session's graph versions, bounded as the module doc says.
#[derive(Debug)]
pub struct GraphLog {
    base: Arc<SceneGraph>,
    deltas: VecDeque<Delta>,
    items: usize,
    newest: Arc<SceneGraph>,
    max_items: usize,
}

impl GraphLog {
    /// Starts with `first`; at most `max_items` node and edge changes are kept after it.
    pub fn new(first: Arc<SceneGraph>, max_items: usize) -> Self {
        Self {
            base: first.clone(),
            deltas: VecDeque::new(),
            items: 0,
            newest: first,
            max_items,
        }
    }

    /// Adds a version; one not newer than the newest is ignored.
    pub fn push(&mut self, graph: Arc<SceneGraph>) {
        if graph.version <= self.newest.version {
            return;
        }
        let delta = Delta::between(&self.newest, &graph);
        self.items += delta.items();
        self.deltas.push_back(delta);
        self.newest = graph;
        while self.items > self.max_items {
            let Some(oldest) = self.deltas.pop_front() else {
                break;
            };
            self.items -= oldest.items();
            self.base = if self.deltas.is_empty() {
                self.newest.clone()
            } else {
                let mut base = self.base.as_ref().clone();
                oldest.apply(&mut base);
                Arc::new(base)
            };
        }
    }

    pub fn newest(&self) -> Arc<SceneGraph> {
        self.newest.clone()
    }

    /// The oldest version that can still be rebuilt.
    pub fn oldest_version(&self) -> u64 {
        self.base.version
    }

    /// The graph as it was at `version` (the newest version at or before it), or `None`
    /// when that is older than the oldest kept.
    pub fn at(&self, version: u64) -> Option<Arc<SceneGraph>> {
        if version >= self.newest.version {
            return Some(self.newest.clone());
        }
        if version < self.base.version {
            return None;
        }
        let mut g = self.base.as_ref().clone();
        for d in self.deltas.iter().take_while(|d| d.version <= version) {
            d.apply(&mut g);
        }
        Some(Arc::new(g))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use sgnav_client::wire::{BBox3, EdgeRange, NodeKind, Provenance};

    fn node(id: &str, confidence: f64) -> GraphNode {
        GraphNode {
            id: id.into(),
            kind: NodeKind::Object,
            label: format!("label {id}"),
            confidence,
            position: [0.0; 3],
            bbox: BBox3 {
                min: [0.0; 3],
                max: [1.0; 3],
            },
            observations: Some(1),
            label_histogram: Vec::new(),
        }
    }

    fn edge(a: &str, b: &str, provenance: Provenance) -> GraphEdge {
        GraphEdge {
            source: a.into(),
            target: b.into(),
            kind: EdgeKind::Spatial,
            relation: "near".into(),
            range: EdgeRange::Short,
            provenance,
        }
    }

    fn graph(version: u64, nodes: Vec<GraphNode>, edges: Vec<GraphEdge>) -> Arc<SceneGraph> {
        Arc::new(SceneGraph {
            session_id: "s".into(),
            version,
            nodes,
            edges,
        })
    }

    /// Versions 0..=5 of a graph that grows, changes a node, changes and removes an edge,
    /// and removes a node.
    fn versions() -> Vec<Arc<SceneGraph>> {
        vec![
            graph(0, vec![], vec![]),
            graph(1, vec![node("a", 0.5)], vec![]),
            graph(
                2,
                vec![node("a", 0.5), node("b", 0.5)],
                vec![edge("a", "b", Provenance::Rule)],
            ),
            graph(
                3,
                vec![node("a", 0.9), node("b", 0.5)],
                vec![edge("a", "b", Provenance::Llm)],
            ),
            graph(
                4,
                vec![node("a", 0.9), node("b", 0.5), node("c", 0.2)],
                vec![edge("b", "c", Provenance::Geometry)],
            ),
            graph(5, vec![node("a", 0.9), node("c", 0.2)], vec![]),
        ]
    }

    /// A log of `all` (oldest first), after checking that it rebuilds every one exactly.
    fn log_of(all: &[Arc<SceneGraph>]) -> GraphLog {
        let mut log = GraphLog::new(all[0].clone(), 1000);
        for g in &all[1..] {
            log.push(g.clone());
        }
        for g in all {
            assert_eq!(
                log.at(g.version).as_deref(),
                Some(g.as_ref()),
                "version {}",
                g.version
            );
        }
        log
    }

    #[test]
    fn every_version_is_rebuilt_exactly() {
        let all = versions();
        let log = log_of(&all);
        assert_eq!(log.at(99).map(|g| g.version), Some(5));
        assert_eq!(log.newest().version, 5);
    }

    #[test]
    fn a_version_that_lists_a_newer_node_first_is_rebuilt_in_its_order() {
        // A room seen first, then an object the view lists ahead of it (as the live graph
        // lists objects before rooms), then a third version holding both unchanged.
        let all = [
            graph(1, vec![node("room-1", 0.9)], vec![]),
            graph(2, vec![node("obj-1", 0.8), node("room-1", 0.9)], vec![]),
            graph(3, vec![node("obj-1", 0.8), node("room-1", 0.95)], vec![]),
        ];
        log_of(&all);
    }

    #[test]
    fn a_version_between_two_kept_is_the_older_one() {
        let mut log = GraphLog::new(graph(2, vec![node("a", 0.1)], vec![]), 1000);
        log.push(graph(7, vec![node("a", 0.2)], vec![]));
        let g = log.at(5).expect("kept");
        assert_eq!((g.version, g.nodes[0].confidence), (2, 0.1));
        assert!(log.at(1).is_none(), "older than the first");
        // Not newer than the newest: ignored.
        log.push(graph(7, vec![], vec![]));
        assert_eq!(log.newest().nodes.len(), 1);
    }

    #[test]
    fn the_cap_folds_the_oldest_changes_into_the_base() {
        let all = versions();
        let mut log = GraphLog::new(all[0].clone(), 6);
        for g in &all[1..] {
            log.push(g.clone());
        }
        assert!(log.items <= 6, "{} items held", log.items);
        let oldest = log.oldest_version();
        assert!(oldest > 0, "the oldest versions went first");
        assert!(log.at(oldest - 1).is_none());
        for g in all.iter().filter(|g| g.version >= oldest) {
            assert_eq!(
                log.at(g.version).as_deref(),
                Some(g.as_ref()),
                "version {}",
                g.version
            );
        }
        // A cap of zero keeps only the newest.
        let mut tiny = GraphLog::new(all[0].clone(), 0);
        for g in &all[1..] {
            tiny.push(g.clone());
        }
        assert_eq!(tiny.oldest_version(), 5);
        assert_eq!(tiny.at(5).as_deref(), Some(all[5].as_ref()));
    }

    #[test]
    fn an_unchanged_version_costs_one_item() {
        let mut log = GraphLog::new(graph(1, vec![node("a", 0.5)], vec![]), 100);
        log.push(graph(2, vec![node("a", 0.5)], vec![]));
        assert_eq!(log.items, 1);
    }
}
