//! A snapshot of the scene graph: nodes and edges with their kinds. The service converts it
//! to the public contract (`sgnav_client::wire::SceneGraph`).

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NodeKind {
    Object,
    Group,
    Room,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum EdgeKind {
    Affiliation,
    Spatial,
    Functional,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum EdgeRange {
    Short,
    Long,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum Provenance {
    Llm,
    Vlm,
    Geometry,
    Rule,
}

impl Provenance {
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Llm => "llm",
            Self::Vlm => "vlm",
            Self::Geometry => "geometry",
            Self::Rule => "rule",
        }
    }
}

#[derive(Debug, Clone, PartialEq)]
pub struct BBox3 {
    pub min: [f64; 3],
    pub max: [f64; 3],
}

#[derive(Debug, Clone, PartialEq)]
pub struct GraphNode {
    pub id: String,
    pub kind: NodeKind,
    pub label: String,
    pub confidence: f64,
    pub position: [f64; 3],
    pub bbox: BBox3,
    /// Objects only: frames the object was seen in.
    pub observations: Option<u32>,
    /// Objects only: how often each label was detected on it, most frequent first.
    pub label_histogram: Vec<LabelCount>,
}

#[derive(Debug, Clone, PartialEq)]
pub struct LabelCount {
    pub label: String,
    pub count: u32,
}

#[derive(Debug, Clone, PartialEq)]
pub struct GraphEdge {
    pub source: String,
    pub target: String,
    pub kind: EdgeKind,
    pub relation: String,
    pub range: EdgeRange,
    pub provenance: Provenance,
}

#[derive(Debug, Clone, PartialEq)]
pub struct SceneGraph {
    pub session_id: String,
    /// Increases by one whenever nodes or edges change.
    pub version: u64,
    pub nodes: Vec<GraphNode>,
    pub edges: Vec<GraphEdge>,
}
