//! Service configuration: embedded defaults, then an optional TOML file, then
//! `SGNAV__SECTION__KEY` environment variables; validated once at start-up so a bad value
//! fails loudly before the port opens.

use figment::Figment;
use figment::providers::{Env, Format, Serialized, Toml};
use serde::{Deserialize, Serialize};
use std::path::Path;

#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct Config {
    pub server: ServerConfig,
    pub session: SessionConfig,
    /// The threads that run per-frame work, off the async I/O workers.
    pub compute: ComputeConfig,
    pub map: MapConfig,
    pub agent: AgentConfig,
    pub navigation: NavigationConfig,
    pub perception: PerceptionConfig,
    /// The online scene graph (objects, groups, rooms, edges); e.g.
    /// `[graph.groups] extra_related_pairs = [["desk", "lamp"]]` extends the paper's
    /// related-category dictionary.
    pub graph: sgnav_core::graph::GraphConfig,
    /// The shared LLM pool for sessions with `reasoner: llm`; e.g.
    /// `[[llm.endpoints]] base_url = "http://gpu-host:8000/v1"`, `model = "..."`,
    /// `dialect = "json_schema"`. No endpoints: only the embedded reasoner is offered.
    pub llm: crate::llm::LlmConfig,
    /// What is kept of each session's decisions and graph versions, and of closed
    /// sessions, for `GET /v1/sessions/{id}/decisions` and the dashboard's timeline.
    pub history: crate::session::HistoryConfig,
    /// Where sessions are kept durably: `url = "sqlite://./sgnav-data/sgnav.db"` (the
    /// default), `"postgres://..."`, or `"none"` (memory only, lost on restart).
    pub storage: crate::storage::StorageConfig,
    /// API keys and roles: `[[auth.keys]] name = "r2" role = "robot" hash = "sha256:..."`
    /// (`sgnav keys new` prints these lines). No keys: authentication is off, which is
    /// allowed only on a loopback address unless `auth.insecure`.
    pub auth: crate::auth::AuthConfig,
    pub log: LogConfig,
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct ServerConfig {
    /// `host:port`; port 0 picks a free port (tests use it).
    pub listen: String,
    /// HTTP request bodies above this are answered 413.
    pub max_body_bytes: usize,
    /// How long in-flight requests may take to finish after SIGTERM.
    pub shutdown_grace_s: f64,
    /// Optional TLS on the same port: `[server.tls] cert_file`, `key_file`, and for client
    /// certificates `client_ca_file` with `client_auth = "optional" | "required"`.
    pub tls: crate::api::tls::TlsConfig,
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct SessionConfig {
    /// Frames queued per session before the API answers 429.
    pub mailbox_capacity: usize,
    /// A session with no request for this long is closed.
    pub idle_timeout_s: f64,
    pub max_sessions: usize,
    /// Seconds a client is told to wait in `Retry-After` when a mailbox is full.
    pub retry_after_s: u32,
    /// Fault injection for tests only: a frame carrying a detection labelled
    /// `__sgnav_fault_injection_panic__` (or `..._stall__`) makes its actor panic (or
    /// stall). Off by default, and refused unless the build has the `fault-injection`
    /// feature, which only the test command enables.
    pub fault_injection: bool,
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct ComputeConfig {
    /// Compute threads shared by all sessions, served round-robin by session; 0 (the
    /// default) is one per available CPU core.
    pub threads: usize,
    /// Serve sessions far above their fair share of the pool (more than twice it, and more
    /// than a quarter core) on as many background threads again, at a lower OS priority
    /// (nice 10), so a flooding robot takes only the CPU the others leave.
    pub background: bool,
}

impl Default for ComputeConfig {
    fn default() -> Self {
        Self {
            threads: 0,
            background: true,
        }
    }
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct MapConfig {
    pub size_cells: usize,
    pub cell_m: f64,
    pub min_depth_m: f64,
    /// Depth beyond this is not used for mapping (the official code uses 5 m).
    pub max_depth_m: f64,
    pub obstacle_min_height_m: f64,
    pub floor_tolerance_m: f64,
    pub pixel_stride: usize,
    /// Fast-marching solver of the planner: `bucketed` (bucket queue, the default) or
    /// `exact` (binary heap, the reference it is tested against; slower, same paths within
    /// the bound its tests state).
    pub planner: String,
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct AgentConfig {
    /// Body height: points up to this height above the floor are obstacles.
    pub height_m: f64,
    pub radius_m: f64,
    pub camera_height_m: f64,
    pub forward_step_m: f64,
    pub turn_deg: f64,
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct NavigationConfig {
    pub policy: String,
    pub reasoner: String,
    pub max_steps: u32,
    /// Stop when the agent is this close (top-down) to a confirmed goal object.
    pub success_distance_m: f64,
    /// Frontier clusters smaller than this are noise.
    pub min_frontier_cells: usize,
    /// Frontiers nearer than this (geodesic) are skipped while farther ones exist.
    pub min_frontier_distance_m: f64,
    pub look_around: bool,
    pub lookahead_m: f64,
    pub heading_tolerance_deg: f64,
    /// A forward step that moved less than this is a collision.
    pub collision_threshold_m: f64,
    /// Goal detections of one object needed before the agent may stop at it.
    pub goal_min_observations: u32,
    pub goal_min_score: f64,
    /// Re-perception (policy `sgnav`): credibility S_thres needed within N_max evidence frames
    /// (frames that saw the candidate or should have).
    pub credibility_threshold: f64,
    pub max_verify_observations: u32,
    /// Re-perception (policy `sgnav`): distinct views (k) a candidate needs besides S_thres.
    pub reperception_min_views: u32,
    /// Weight w of the travel term in the scene-graph frontier utility
    /// U = P_fro / max P_fro + w · T(d) + w_room · R / max R; 0 ranks by the paper's P_fro
    /// alone (with `frontier_room_weight` 0 too).
    pub frontier_travel_weight: f64,
    /// Weight w_room of the room term: R is the goal's prior in the room the frontier lies in
    /// or borders (blended with the untyped prior by the room type's confidence); 0 turns
    /// room-level choice off.
    pub frontier_room_weight: f64,
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct PerceptionConfig {
    pub max_detections: usize,
    pub max_label_len: usize,
    pub detection_min_depth_m: f64,
    pub detection_max_depth_m: f64,
    pub max_image_pixels: u64,
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct LogConfig {
    /// `text` or `json`.
    pub format: String,
    /// A tracing `EnvFilter` directive; `RUST_LOG` overrides it.
    pub filter: String,
}

impl Default for ServerConfig {
    fn default() -> Self {
        Self {
            listen: "127.0.0.1:8080".to_string(),
            max_body_bytes: 16 * 1024 * 1024,
            shutdown_grace_s: 10.0,
            tls: crate::api::tls::TlsConfig::default(),
        }
    }
}

impl Default for SessionConfig {
    fn default() -> Self {
        Self {
            mailbox_capacity: 8,
            idle_timeout_s: 300.0,
            max_sessions: 1024,
            retry_after_s: 1,
            fault_injection: false,
        }
    }
}

impl Default for MapConfig {
    fn default() -> Self {
        Self {
            size_cells: 800,
            cell_m: 0.05,
            min_depth_m: 0.1,
            max_depth_m: 5.0,
            obstacle_min_height_m: 0.1,
            floor_tolerance_m: 0.05,
            pixel_stride: 2,
            planner: sgnav_core::mapping::FmmSolver::default()
                .as_str()
                .to_string(),
        }
    }
}

impl Default for AgentConfig {
    fn default() -> Self {
        Self {
            height_m: 1.5,
            radius_m: 0.18,
            camera_height_m: 0.88,
            forward_step_m: 0.25,
            turn_deg: 30.0,
        }
    }
}

impl Default for NavigationConfig {
    fn default() -> Self {
        Self {
            policy: "fbe".to_string(),
            reasoner: "embedded".to_string(),
            max_steps: 500,
            success_distance_m: 1.0,
            min_frontier_cells: 8,
            min_frontier_distance_m: 1.6,
            look_around: true,
            lookahead_m: 0.5,
            heading_tolerance_deg: 16.0,
            collision_threshold_m: 0.08,
            goal_min_observations: 2,
            goal_min_score: 0.3,
            credibility_threshold: 0.8,
            max_verify_observations: 10,
            reperception_min_views: 3,
            frontier_travel_weight: 0.5,
            frontier_room_weight: 1.0,
        }
    }
}

impl Default for PerceptionConfig {
    fn default() -> Self {
        Self {
            max_detections: 256,
            max_label_len: 64,
            detection_min_depth_m: 0.1,
            detection_max_depth_m: 10.0,
            max_image_pixels: 4096 * 4096,
        }
    }
}

impl Default for LogConfig {
    fn default() -> Self {
        Self {
            format: "text".to_string(),
            filter: "info".to_string(),
        }
    }
}

/// Why a configuration could not be used.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    #[error("configuration could not be read: {0}")]
    Load(#[from] Box<figment::Error>),
    #[error("configuration file {0} does not exist")]
    MissingFile(String),
    #[error("invalid configuration: {0}")]
    Invalid(String),
}

impl Config {
    /// Defaults, then `file` if given, then `SGNAV__SECTION__KEY` variables; validated.
    pub fn load(file: Option<&Path>) -> Result<Self, ConfigError> {
        let cfg = Self::load_unvalidated(file)?;
        cfg.validate()?;
        Ok(cfg)
    }

    /// As [`Config::load`], for a caller that changes values (command-line flags) and
    /// then calls [`Config::validate`] itself.
    pub fn load_unvalidated(file: Option<&Path>) -> Result<Self, ConfigError> {
        let mut fig = Figment::from(Serialized::defaults(Config::default()));
        if let Some(path) = file {
            if !path.exists() {
                return Err(ConfigError::MissingFile(path.display().to_string()));
            }
            fig = fig.merge(Toml::file(path));
        }
        fig = fig.merge(Env::prefixed("SGNAV__").split("__"));
        fig.extract().map_err(|e| ConfigError::Load(Box::new(e)))
    }

    /// Every problem found, one per line, so an operator fixes them in one pass.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let mut bad: Vec<String> = Vec::new();
        let mut positive = |name: &str, v: f64| {
            if !(v.is_finite() && v > 0.0) {
                bad.push(format!("{name} must be a positive number, got {v}"));
            }
        };
        positive("server.shutdown_grace_s", self.server.shutdown_grace_s);
        positive("session.idle_timeout_s", self.session.idle_timeout_s);
        positive("map.cell_m", self.map.cell_m);
        positive("map.max_depth_m", self.map.max_depth_m);
        positive("map.obstacle_min_height_m", self.map.obstacle_min_height_m);
        positive("map.floor_tolerance_m", self.map.floor_tolerance_m);
        positive("agent.height_m", self.agent.height_m);
        positive("agent.radius_m", self.agent.radius_m);
        positive("agent.camera_height_m", self.agent.camera_height_m);
        positive("agent.forward_step_m", self.agent.forward_step_m);
        positive("agent.turn_deg", self.agent.turn_deg);
        positive(
            "navigation.success_distance_m",
            self.navigation.success_distance_m,
        );
        positive("navigation.lookahead_m", self.navigation.lookahead_m);
        positive(
            "navigation.heading_tolerance_deg",
            self.navigation.heading_tolerance_deg,
        );
        positive(
            "navigation.collision_threshold_m",
            self.navigation.collision_threshold_m,
        );
        positive(
            "navigation.credibility_threshold",
            self.navigation.credibility_threshold,
        );
        positive(
            "perception.detection_max_depth_m",
            self.perception.detection_max_depth_m,
        );
        for (name, w) in [
            (
                "navigation.frontier_travel_weight",
                self.navigation.frontier_travel_weight,
            ),
            (
                "navigation.frontier_room_weight",
                self.navigation.frontier_room_weight,
            ),
        ] {
            if !(w.is_finite() && w >= 0.0) {
                bad.push(format!("{name} must be >= 0, got {w}"));
            }
        }
        if !(self.map.min_depth_m.is_finite() && self.map.min_depth_m >= 0.0) {
            bad.push(format!(
                "map.min_depth_m must be >= 0, got {}",
                self.map.min_depth_m
            ));
        }
        if self.map.min_depth_m >= self.map.max_depth_m {
            bad.push("map.min_depth_m must be below map.max_depth_m".to_string());
        }
        if !(16..=8192).contains(&self.map.size_cells) {
            bad.push(format!(
                "map.size_cells must be within 16..=8192, got {}",
                self.map.size_cells
            ));
        }
        if self.map.pixel_stride == 0 || self.map.pixel_stride > 16 {
            bad.push("map.pixel_stride must be within 1..=16".to_string());
        }
        bad.extend(self.server.tls.problems());
        if let Err(e) = self.storage.validate() {
            bad.push(e);
        }
        if sgnav_core::mapping::FmmSolver::parse(&self.map.planner).is_none() {
            let names: Vec<&str> = sgnav_core::mapping::FmmSolver::ALL
                .iter()
                .map(|s| s.as_str())
                .collect();
            bad.push(format!(
                "map.planner must be one of {}, got {:?}",
                names.join(", "),
                self.map.planner
            ));
        }
        if self.agent.height_m <= self.map.obstacle_min_height_m {
            bad.push("agent.height_m must be above map.obstacle_min_height_m".to_string());
        }
        let min_turn = crate::session::spec::MIN_TURN_DEG;
        if !(min_turn..180.0).contains(&self.agent.turn_deg) {
            bad.push(format!(
                "agent.turn_deg must be within [{min_turn}, 180), got {}",
                self.agent.turn_deg
            ));
        }
        if self.session.mailbox_capacity == 0 {
            bad.push("session.mailbox_capacity must be at least 1".to_string());
        }
        if self.session.fault_injection && !cfg!(feature = "fault-injection") {
            bad.push(
                "session.fault_injection needs a build with `--features fault-injection` \
                 (test builds only; a release build has no fault-injection code)"
                    .to_string(),
            );
        }
        if self.session.max_sessions == 0 {
            bad.push("session.max_sessions must be at least 1".to_string());
        }
        if self.server.max_body_bytes < 1024 {
            bad.push("server.max_body_bytes must be at least 1024".to_string());
        }
        if self.navigation.reperception_min_views == 0 {
            bad.push("navigation.reperception_min_views must be at least 1".to_string());
        }
        if self.navigation.max_verify_observations == 0 {
            bad.push("navigation.max_verify_observations must be at least 1".to_string());
        }
        if self.navigation.max_steps == 0 {
            bad.push("navigation.max_steps must be at least 1".to_string());
        }
        if self.perception.max_detections == 0 {
            bad.push("perception.max_detections must be at least 1".to_string());
        }
        if !matches!(self.log.format.as_str(), "text" | "json") {
            bad.push(format!(
                "log.format must be text or json, got {:?}",
                self.log.format
            ));
        }
        if !(self.history.recent_ttl_s.is_finite() && self.history.recent_ttl_s >= 0.0) {
            bad.push(format!(
                "history.recent_ttl_s must be a number of seconds, got {}",
                self.history.recent_ttl_s
            ));
        }
        bad.extend(self.llm.problems());
        if self.navigation.reasoner.trim() == "llm" && self.llm.endpoints.is_empty() {
            bad.push("navigation.reasoner is llm but llm.endpoints is empty".to_string());
        }
        if let Err(e) = sgnav_core::navigation::Policy::parse(&self.navigation.policy) {
            bad.push(format!("navigation.policy: {e}"));
        }
        if let Err(e) = sgnav_core::navigation::Reasoner::parse(&self.navigation.reasoner) {
            bad.push(format!("navigation.reasoner: {e}"));
        }
        if self.server.listen.parse::<std::net::SocketAddr>().is_err() {
            bad.push(format!(
                "server.listen must be host:port with a numeric host, got {:?}",
                self.server.listen
            ));
        }
        bad.extend(self.auth.problems(&self.server.listen));
        if let Err(e) = sgnav_core::graph::OnlineGraph::new(self.graph.clone()) {
            bad.push(format!("graph: {e}"));
        }
        if bad.is_empty() {
            Ok(())
        } else {
            Err(ConfigError::Invalid(bad.join("; ")))
        }
    }
}

#[cfg(test)]
#[allow(clippy::result_large_err)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_valid_and_match_the_paper() {
        let c = Config::default();
        c.validate().unwrap();
        assert_eq!(c.map.size_cells, 800);
        assert_eq!(c.map.cell_m, 0.05);
        assert_eq!(c.agent.forward_step_m, 0.25);
        assert_eq!(c.agent.turn_deg, 30.0);
        assert_eq!(c.navigation.max_steps, 500);
        assert_eq!(c.navigation.success_distance_m, 1.0);
        // Re-perception: S_thres = 0.8 within N_max = 10 observations.
        assert_eq!(c.navigation.credibility_threshold, 0.8);
        assert_eq!(c.navigation.max_verify_observations, 10);
    }

    #[test]
    fn file_then_env_override() {
        figment::Jail::expect_with(|jail| {
            jail.create_file(
                "sgnav.toml",
                "[map]\ncell_m = 0.1\n[agent]\nradius_m = 0.3\n",
            )?;
            jail.set_env("SGNAV__AGENT__RADIUS_M", "0.25");
            let c = Config::load(Some(Path::new("sgnav.toml"))).map_err(|e| e.to_string())?;
            assert_eq!(c.map.cell_m, 0.1);
            assert_eq!(c.agent.radius_m, 0.25);
            Ok(())
        });
    }

    #[test]
    fn invalid_values_are_listed() {
        figment::Jail::expect_with(|jail| {
            jail.set_env("SGNAV__MAP__CELL_M", "-1");
            jail.set_env("SGNAV__NAVIGATION__POLICY", "teleport");
            let err = Config::load(None).err().ok_or("should fail")?.to_string();
            assert!(err.contains("map.cell_m"), "{err}");
            assert!(err.contains("navigation.policy"), "{err}");
            Ok(())
        });
    }

    #[test]
    fn planner_solver_is_chosen_by_name() {
        figment::Jail::expect_with(|jail| {
            assert_eq!(Config::default().map.planner, "bucketed");
            jail.set_env("SGNAV__MAP__PLANNER", "exact");
            let c = Config::load(None).map_err(|e| e.to_string())?;
            assert_eq!(c.map.planner, "exact");
            jail.set_env("SGNAV__MAP__PLANNER", "heap");
            let err = Config::load(None).err().ok_or("should fail")?.to_string();
            assert!(
                err.contains("map.planner must be one of bucketed, exact"),
                "{err}"
            );
            Ok(())
        });
    }

    #[test]
    fn graph_dictionary_extends_through_config() {
        figment::Jail::expect_with(|jail| {
            jail.create_file(
                "sgnav.toml",
                "[graph.groups]\nextra_related_pairs = [[\"desk\", \"lamp\"]]\n",
            )?;
            let c = Config::load(Some(Path::new("sgnav.toml"))).map_err(|e| e.to_string())?;
            assert_eq!(
                c.graph.groups.extra_related_pairs,
                vec![("desk".to_string(), "lamp".to_string())]
            );
            Ok(())
        });
    }

    #[test]
    fn unknown_keys_are_rejected() {
        figment::Jail::expect_with(|jail| {
            jail.set_env("SGNAV__MAP__CELLS_M", "0.1");
            assert!(Config::load(None).is_err());
            Ok(())
        });
    }

    #[test]
    fn llm_endpoints_from_file_and_env() {
        figment::Jail::expect_with(|jail| {
            jail.create_file(
                "sgnav.toml",
                "[[llm.endpoints]]\nbase_url = \"http://gpu:8000/v1\"\nmodel = \"m\"\n",
            )?;
            let c = Config::load(Some(Path::new("sgnav.toml"))).map_err(|e| e.to_string())?;
            assert_eq!(c.llm.endpoints[0].dialect, crate::llm::Dialect::JsonSchema);
            assert_eq!(c.llm.endpoints[0].max_concurrent, 4);
            jail.set_env(
                "SGNAV__LLM__ENDPOINTS",
                "[{base_url=\"http://127.0.0.1:8000/v1\", model=\"s\", dialect=\"json_object\"}]",
            );
            let c = Config::load(None).map_err(|e| e.to_string())?;
            assert_eq!(c.llm.endpoints[0].dialect, crate::llm::Dialect::JsonObject);
            jail.set_env(
                "SGNAV__LLM__ENDPOINTS",
                "[{base_url=\"ftp://x\", model=\"\"}]",
            );
            let err = Config::load(None).err().ok_or("should fail")?.to_string();
            assert!(err.contains("llm.endpoints[0].base_url"), "{err}");
            assert!(err.contains("llm.endpoints[0].model"), "{err}");
            Ok(())
        });
    }
}
