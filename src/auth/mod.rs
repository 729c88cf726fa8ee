//! Who is calling and what they may do: bearer API keys, each with a role (`robot`,
//! `viewer`, `admin`), kept in the configuration only as SHA-256 hashes. This module knows
//! nothing of HTTP or gRPC: the API layer extracts the bearer token and maps the answers
//! here to 401/403 and UNAUTHENTICATED/PERMISSION_DENIED.

mod config;
mod keys;
mod policy;
mod quota;
mod ticket;

pub use config::{AuthConfig, KeyConfig, MetricsAccess};
pub use keys::{KEY_PREFIX, KeyHash, KeyRing, new_key};
pub use policy::{Access, Denied};
pub use quota::{FrameBucket, Quota};
pub use ticket::Tickets;

use serde::{Deserialize, Serialize};
use std::sync::Arc;

/// What a key may do; the full table is the README's authorization matrix.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Role {
    /// Creates sessions; reads and writes only the sessions it created.
    Robot,
    /// Reads every session, graph, map, event stream and decision history (the
    /// dashboard's role); writes nothing.
    Viewer,
    /// Everything, including deleting any session and the LLM pool's details.
    Admin,
}

impl Role {
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Robot => "robot",
            Self::Viewer => "viewer",
            Self::Admin => "admin",
        }
    }

    pub fn parse(s: &str) -> Option<Self> {
        match s {
            "robot" => Some(Self::Robot),
            "viewer" => Some(Self::Viewer),
            "admin" => Some(Self::Admin),
            _ => None,
        }
    }
}

/// The caller of one request, as authenticated.
#[derive(Clone)]
pub struct Principal {
    /// The key's configured name; `anonymous` with authentication off.
    pub name: Arc<str>,
    pub role: Role,
    /// False when authentication is off: the caller is then treated as an admin and
    /// the sessions it creates have no owner.
    pub keyed: bool,
    /// The key's limits (none with authentication off, or for a ticket).
    pub quota: Quota,
    /// The key's frame-rate bucket, shared by all its requests; `None`: no rate limit.
    pub frames: Option<Arc<FrameBucket>>,
}

impl PartialEq for Principal {
    fn eq(&self, other: &Self) -> bool {
        (self.name.as_ref(), self.role, self.keyed)
            == (other.name.as_ref(), other.role, other.keyed)
    }
}

impl std::fmt::Debug for Principal {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Principal")
            .field("name", &self.name)
            .field("role", &self.role)
            .field("keyed", &self.keyed)
            .finish_non_exhaustive()
    }
}

impl Principal {
    /// A caller with `role` and no limits (tickets; tests).
    pub fn new(name: &str, role: Role, keyed: bool) -> Self {
        Self {
            name: Arc::from(name),
            role,
            keyed,
            quota: Quota::default(),
            frames: None,
        }
    }

    /// The caller when no keys are configured (loopback, or `--insecure`).
    pub fn unauthenticated() -> Self {
        Self::new("anonymous", Role::Admin, false)
    }

    /// Takes one frame from the key's rate, or the seconds until the next is allowed.
    pub fn take_frame(&self) -> Result<(), f64> {
        match &self.frames {
            Some(bucket) => bucket.take(std::time::Instant::now()),
            None => Ok(()),
        }
    }

    /// A limit of 0 in a quota means none.
    pub fn max_sessions(&self) -> Option<usize> {
        (self.quota.max_sessions > 0).then_some(self.quota.max_sessions)
    }

    pub fn llm_question_budget(&self) -> Option<u64> {
        (self.quota.llm_questions_per_session > 0).then_some(self.quota.llm_questions_per_session)
    }

    /// The owner recorded on sessions this caller creates.
    pub fn owner(&self) -> Option<&str> {
        self.keyed.then_some(self.name.as_ref())
    }
}

/// Everything the API layer needs to authenticate requests, built once at start-up.
pub struct Auth {
    pub keys: KeyRing,
    pub tickets: Tickets,
    pub metrics: MetricsAccess,
}

impl Auth {
    pub fn from_config(cfg: &AuthConfig) -> Result<Self, AuthConfigError> {
        Ok(Self {
            keys: KeyRing::from_config(cfg)?,
            tickets: Tickets::new(cfg.ticket_ttl_s)?,
            metrics: cfg.metrics,
        })
    }

    /// True when requests must carry a key.
    pub fn enabled(&self) -> bool {
        !self.keys.is_empty()
    }
}

/// Why the key configuration cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum AuthConfigError {
    #[error("auth.keys_file {path}: {reason}")]
    KeysFile { path: String, reason: String },
    #[error("{0}")]
    Invalid(String),
    #[error("no randomness for the event-stream ticket key: {0}")]
    Random(String),
}
