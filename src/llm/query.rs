//! The questions the reasoning layer asks an LLM, and their validated answers.
//!
//! A question is keyed by content only (categories, subgraph text), never by session, so the
//! same question from two robots is one cache entry and one request in flight.

/// Which queue a question waits in. Decision-path questions are served before edge
/// questions: a robot waits on the former, only the graph's edge labels on the latter.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Priority {
    Decision,
    Edge,
}

impl Priority {
    pub const ALL: [Priority; 2] = [Priority::Decision, Priority::Edge];

    pub fn as_str(self) -> &'static str {
        match self {
            Self::Decision => "decision",
            Self::Edge => "edge",
        }
    }
}

/// A subgraph as the prompts show it: node labels and "a REL b" edge sentences.
#[derive(Debug, Clone, PartialEq, Eq, Hash, serde::Serialize)]
pub struct SubgraphText {
    pub nodes: Vec<String>,
    pub edges: Vec<String>,
}

/// One question. The four chain-of-thought steps are separate questions, as in the paper's
/// appendix, so that steps 1 and 2 (which depend only on the categories) are shared by every
/// session and every subgraph with the same centre.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub enum Query {
    /// Edge prompt, one pair; the pool merges queued pairs into one prompt.
    Relation { object1: String, object2: String },
    /// CoT step 1: the most likely distance between the centre object and the goal.
    ObjectDistance { object: String, goal: String },
    /// CoT step 2: a question about the object and the goal.
    Question { object: String, goal: String },
    /// CoT step 3: the step-2 question answered from the subgraph.
    Answer {
        subgraph: SubgraphText,
        question: String,
    },
    /// CoT step 4: the subgraph's distance to the goal, given the conversation so far.
    SubgraphDistance {
        subgraph: SubgraphText,
        goal: String,
        /// Steps 1–3 as the conversation the paper's step 4 refers to.
        object: String,
        object_distance: String,
        question: String,
        answer: String,
    },
    /// Room type from the objects in a room, one of `choices`.
    RoomType {
        objects: Vec<String>,
        choices: Vec<String>,
    },
}

impl Query {
    pub fn kind(&self) -> &'static str {
        match self {
            Self::Relation { .. } => "relation",
            Self::ObjectDistance { .. } => "object_distance",
            Self::Question { .. } => "question",
            Self::Answer { .. } => "answer",
            Self::SubgraphDistance { .. } => "subgraph_distance",
            Self::RoomType { .. } => "room_type",
        }
    }

    pub fn priority(&self) -> Priority {
        match self {
            Self::Relation { .. } => Priority::Edge,
            _ => Priority::Decision,
        }
    }
}

/// A validated answer.
#[derive(Debug, Clone, PartialEq)]
pub enum Reply {
    /// The relation text as the model wrote it (canonicalised by the reasoning layer);
    /// `None` when it said there is none.
    Relation(Option<String>),
    Distance {
        distance_m: f32,
        reason: String,
    },
    Question(String),
    Answer(String),
    RoomType {
        room: String,
        confidence: f32,
    },
}
