//! The `[auth]` configuration: keys (inline, from `SGNAV__AUTH__KEYS`, or from a mounted
//! file), who may read `/metrics`, the event-stream ticket lifetime, and the explicit
//! `insecure` escape from the secure-by-default rule.

use super::Role;
use super::keys::KeyHash;
use super::quota::Quota;
use serde::{Deserialize, Serialize};

/// One API key as configured: never the key itself, only its hash.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct KeyConfig {
    /// Shown in logs and recorded as the owner of the sessions the key creates.
    pub name: String,
    pub role: Role,
    /// `sha256:<64 hex digits>`, as `sgnav keys new` prints it.
    pub hash: String,
    /// This key's limits, replacing `auth.quota` for it (fields left out: no limit).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub quota: Option<Quota>,
}

/// Who may read `/metrics`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum MetricsAccess {
    /// Anyone who can reach the port (a scraper without credentials).
    Open,
    /// A viewer or admin key (the default).
    #[default]
    Key,
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct AuthConfig {
    /// Keys as `[[auth.keys]] name = "r2" role = "robot" hash = "sha256:..."`.
    pub keys: Vec<KeyConfig>,
    /// A TOML file with more `[[keys]]` entries (e.g. a mounted Kubernetes Secret);
    /// read once at start-up.
    pub keys_file: Option<String>,
    pub metrics: MetricsAccess,
    /// Every key's limits unless its entry has its own `quota`: `max_sessions`,
    /// `frames_per_s`, `frame_burst`, `llm_questions_per_session` (0: no limit).
    pub quota: Quota,
    /// How long a ticket for `GET /v1/sessions/{id}/events?ticket=` may be redeemed.
    pub ticket_ttl_s: f64,
    /// Serve on a non-loopback address with no keys (everyone is admin). Off by default;
    /// `sgnav serve --insecure` turns it on.
    pub insecure: bool,
}

impl Default for AuthConfig {
    fn default() -> Self {
        Self {
            keys: Vec::new(),
            keys_file: None,
            metrics: MetricsAccess::Key,
            quota: Quota::default(),
            ticket_ttl_s: 60.0,
            insecure: false,
        }
    }
}

/// Key names are 1 to 64 of `A-Z a-z 0-9 . _ -`: they appear in logs, tickets and the
/// `owner` field.
pub(super) fn check_name(name: &str) -> Result<(), String> {
    let ok = !name.is_empty()
        && name.len() <= 64
        && name
            .bytes()
            .all(|b| b.is_ascii_alphanumeric() || matches!(b, b'.' | b'_' | b'-'));
    if ok {
        Ok(())
    } else {
        Err(format!(
            "must be 1 to 64 of A-Z a-z 0-9 . _ -, got {name:?}"
        ))
    }
}

/// The file `auth.keys_file` names.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct KeysFile {
    #[serde(default)]
    pub keys: Vec<KeyConfig>,
}

impl AuthConfig {
    /// Every problem, for `Config::validate`; `listen` is `server.listen`.
    pub fn problems(&self, listen: &str) -> Vec<String> {
        let mut bad = Vec::new();
        for (i, k) in self.keys.iter().enumerate() {
            if let Err(e) = check_name(&k.name) {
                bad.push(format!("auth.keys[{i}].name {e}"));
            }
            if let Err(e) = KeyHash::parse(&k.hash) {
                bad.push(format!("auth.keys[{i}].hash: {e}"));
            }
            if let Some(q) = &k.quota {
                bad.extend(q.problems(&format!("auth.keys[{i}].quota")));
            }
        }
        bad.extend(self.quota.problems("auth.quota"));
        if !(self.ticket_ttl_s.is_finite() && self.ticket_ttl_s > 0.0) {
            bad.push(format!(
                "auth.ticket_ttl_s must be a positive number, got {}",
                self.ticket_ttl_s
            ));
        }
        if let Some(path) = &self.keys_file
            && !std::path::Path::new(path).is_file()
        {
            bad.push(format!("auth.keys_file {path} does not exist"));
        }
        let loopback = listen
            .parse::<std::net::SocketAddr>()
            .map(|a| a.ip().is_loopback())
            .unwrap_or(false);
        if !loopback && self.keys.is_empty() && self.keys_file.is_none() && !self.insecure {
            bad.push(format!(
                "refusing to serve {listen} (not loopback) without API keys: anyone who can \
                 reach it could read every robot's map and delete its sessions. Create keys \
                 with `sgnav keys new --role robot --name NAME` and put the printed lines in \
                 [[auth.keys]] (or auth.keys_file), or pass --insecure (auth.insecure = true) \
                 to serve without authentication"
            ));
        }
        bad
    }
}
