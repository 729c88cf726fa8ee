//! Subgraphs as the paper defines them: each object node with its parent nodes (its group
//! and room) and the objects it is directly connected to. Reasoning prompts one subgraph at a
//! time, so each carries a content signature for caching its answers.

use std::collections::{BTreeMap, BTreeSet};

use super::types::{EdgeKind, GraphEdge, GraphNode, NodeKind, SceneGraph};
use sgnav_codec::Fnv1a;

#[derive(Debug, Clone, PartialEq)]
pub struct Subgraph {
    /// Node id of the central object, e.g. `obj-3`.
    pub center: String,
    pub center_label: String,
    /// The centre first, then its parents, then its neighbours, in snapshot order.
    pub nodes: Vec<GraphNode>,
    /// Snapshot edges among `nodes`, in snapshot order.
    pub edges: Vec<GraphEdge>,
    /// FNV-1a over the centre's label, the other nodes' kinds and labels, and the edges as
    /// "source label, relation, target label", each list sorted: equal content gives an
    /// equal signature in any run, across sessions, whatever the ids. Ranges and provenance
    /// are left out because a prompt does not show them.
    pub signature: u64,
}

fn kind_name(kind: NodeKind) -> &'static str {
    match kind {
        NodeKind::Object => "object",
        NodeKind::Group => "group",
        NodeKind::Room => "room",
    }
}

/// One subgraph per object node of `graph`, in node order.
pub fn subgraphs_of(graph: &SceneGraph) -> Vec<Subgraph> {
    let by_id: BTreeMap<&str, (usize, &GraphNode)> = graph
        .nodes
        .iter()
        .enumerate()
        .map(|(i, n)| (n.id.as_str(), (i, n)))
        .collect();
    let mut parents: BTreeMap<&str, BTreeSet<usize>> = BTreeMap::new();
    let mut neighbours: BTreeMap<&str, BTreeSet<usize>> = BTreeMap::new();
    for e in &graph.edges {
        let (Some(&(si, _)), Some(&(ti, _))) =
            (by_id.get(e.source.as_str()), by_id.get(e.target.as_str()))
        else {
            continue;
        };
        if e.kind == EdgeKind::Affiliation {
            parents.entry(e.target.as_str()).or_default().insert(si);
        } else {
            neighbours.entry(e.source.as_str()).or_default().insert(ti);
            neighbours.entry(e.target.as_str()).or_default().insert(si);
        }
    }
    let empty = BTreeSet::new();
    graph
        .nodes
        .iter()
        .enumerate()
        .filter(|(_, n)| n.kind == NodeKind::Object)
        .map(|(ci, center)| {
            let mut members: Vec<usize> = vec![ci];
            members.extend(parents.get(center.id.as_str()).unwrap_or(&empty).iter());
            members.extend(
                neighbours
                    .get(center.id.as_str())
                    .unwrap_or(&empty)
                    .iter()
                    .filter(|&&i| i != ci),
            );
            let nodes: Vec<GraphNode> = members
                .iter()
                .filter_map(|&i| graph.nodes.get(i).cloned())
                .collect();
            let ids: BTreeSet<&str> = nodes.iter().map(|n| n.id.as_str()).collect();
            let edges: Vec<GraphEdge> = graph
                .edges
                .iter()
                .filter(|e| ids.contains(e.source.as_str()) && ids.contains(e.target.as_str()))
                .cloned()
                .collect();
            let label_of = |id: &str| by_id.get(id).map_or("", |(_, n)| n.label.as_str());
            let mut h = Fnv1a::default();
            h.field(&center.label);
            let mut node_keys: Vec<String> = nodes
                .iter()
                .skip(1)
                .map(|n| format!("{}:{}", kind_name(n.kind), n.label))
                .collect();
            node_keys.sort();
            let mut edge_keys: Vec<String> = edges
                .iter()
                .map(|e| {
                    format!(
                        "{}|{}|{}",
                        label_of(&e.source),
                        e.relation,
                        label_of(&e.target)
                    )
                })
                .collect();
            edge_keys.sort();
            h.field("nodes");
            node_keys.iter().for_each(|k| h.field(k));
            h.field("edges");
            edge_keys.iter().for_each(|k| h.field(k));
            Subgraph {
                center: center.id.clone(),
                center_label: center.label.clone(),
                nodes,
                edges,
                signature: h.finish(),
            }
        })
        .collect()
}
