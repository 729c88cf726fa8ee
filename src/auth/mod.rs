//! Who is calling and what they may do: bearer API keys, each with a role (`robot`,
//! `viewer`, `admin`), kept in the configuration only as SHA-256 hashes. This module knows
//! nothing of HTTP or gRPC: the API layer extracts the bearer token and maps the answers
//! here to 401/403 and UNAUTHENTICATED/PERMISSION_DENIED.

mod config;
mod keys;
mod policy;
mod ticket;

pub use config::{AuthConfig, KeyConfig, MetricsAccess};
pub use keys::{KEY_PREFIX, KeyHash, KeyRing, new_key};
pub use policy::{Access, Denied};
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
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Principal {
    /// The key's configured name; `anonymous` with authentication off.
    pub name: Arc<str>,
    pub role: Role,
    /// False when authentication is off: the caller is then treated as an admin and
    /// the sessions it creates have no owner.
    pub keyed: bool,
}

impl Principal {
    /// The caller when no keys are configured (loopback, or `--insecure`).
    pub fn unauthenticated() -> Self {
        Self {
            name: Arc::from("anonymous"),
            role: Role::Admin,
            keyed: false,
        }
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
