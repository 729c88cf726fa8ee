//! The shared LLM layer: OpenAI-compatible endpoints behind one pool that every session
//! uses, and the [`LlmReasoner`] that puts the core's `Reasoner` interface on top of it.
//! The pool knows questions and answers, not scene graphs: the reasoner turns graph content
//! into [`Query`] values and reads [`Reply`] values back.

mod breaker;
mod cache;
pub mod client;
pub mod config;
pub mod metrics;
mod pool;
pub mod prompts;
pub mod query;
mod queue;
mod reasoner;

pub use config::{Dialect, EndpointConfig, LlmConfig};
pub use metrics::LlmMetrics;
pub use pool::{LlmError, LlmPool, PoolStatus, SessionLlmStats, Ticket};
pub use query::{Priority, Query, Reply, SubgraphText};
pub use reasoner::{LlmReasoner, LlmTraffic, Outstanding};
