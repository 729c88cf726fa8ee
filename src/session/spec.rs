//! A session's fixed parameters, resolved once at creation from the request and the
//! service configuration so the actor never re-validates them.

use crate::config::Config;
use serde::{Deserialize, Serialize};
pub use sgnav_client::wire::{
    AgentRequest, AgentSpec, CameraRequest, CameraSpec, CreateSessionRequest, OptionsRequest,
};
use sgnav_core::geom::Intrinsics;
use sgnav_core::mapping::{FmmSolver, GridSpec, IntegrateParams};
use sgnav_core::navigation::{NavParams, OptionError, Policy, Reasoner};
use sgnav_core::perception::LiftParams;

/// Resolved options, with the policy and reasoner as the core's types.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct OptionsSpec {
    pub policy: Policy,
    pub reasoner: Reasoner,
    pub seed: u64,
    pub max_steps: u32,
    pub success_distance_m: f64,
    pub sync_llm: bool,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SessionSpec {
    /// The goal as the client wrote it.
    pub goal: String,
    /// Lower-case, article-free form matched against detection labels.
    pub goal_label: String,
    pub camera: CameraSpec,
    pub agent: AgentSpec,
    pub options: OptionsSpec,
}

/// A create request that cannot be honoured; `field` names the offending JSON path.
#[derive(Debug, Clone, thiserror::Error, PartialEq)]
#[error("{field}: {message}")]
pub struct SpecError {
    pub field: &'static str,
    pub message: String,
    /// True when the value is well-formed but names something this build cannot run.
    pub unsupported: bool,
}

fn invalid(field: &'static str, message: impl Into<String>) -> SpecError {
    SpecError {
        field,
        message: message.into(),
        unsupported: false,
    }
}

fn option_error(field: &'static str, e: OptionError) -> SpecError {
    SpecError {
        field,
        unsupported: matches!(e, OptionError::NotAvailable { .. }),
        message: e.to_string(),
    }
}

/// Turns free text such as "a toilet" or " The TV " into the label detectors report.
pub fn normalize_label(text: &str) -> String {
    let lower = text.trim().to_lowercase();
    let words: Vec<&str> = lower.split_whitespace().collect();
    let skip = match words.first() {
        Some(&("a" | "an" | "the")) if words.len() > 1 => 1,
        _ => 0,
    };
    words[skip..].join(" ")
}

const MAX_CAMERA_SIDE: u32 = 4096;
/// The smallest turn a session may ask for (also the configuration's floor).
pub const MIN_TURN_DEG: f64 = 1.0;

impl SessionSpec {
    pub fn resolve(req: &CreateSessionRequest, cfg: &Config) -> Result<Self, SpecError> {
        Self::resolve_with(req, cfg, !cfg.llm.endpoints.is_empty())
    }

    /// [`SessionSpec::resolve`] for an offline replay, which answers `reasoner: llm`
    /// sessions from their recorded answers and so needs no LLM endpoint.
    pub fn resolve_for_replay(req: &CreateSessionRequest, cfg: &Config) -> Result<Self, SpecError> {
        Self::resolve_with(req, cfg, true)
    }

    fn resolve_with(
        req: &CreateSessionRequest,
        cfg: &Config,
        llm_available: bool,
    ) -> Result<Self, SpecError> {
        let goal_label = normalize_label(&req.goal);
        if goal_label.is_empty() {
            return Err(invalid("goal", "must name an object, e.g. \"bed\""));
        }
        if goal_label.chars().count() > cfg.perception.max_label_len {
            return Err(invalid(
                "goal",
                format!("longer than {} characters", cfg.perception.max_label_len),
            ));
        }
        let camera = resolve_camera(&req.camera)?;
        let agent = resolve_agent(req.agent.as_ref(), cfg)?;
        let options = resolve_options(req.options.as_ref(), cfg, llm_available)?;
        Ok(Self {
            goal: req.goal.trim().to_string(),
            goal_label,
            camera,
            agent,
            options,
        })
    }

    /// The navigator's parameters: this session's agent and options over the service
    /// configuration's map and navigation settings.
    pub fn nav_params(&self, cfg: &Config) -> NavParams {
        let n = &cfg.navigation;
        let m = &cfg.map;
        NavParams {
            goal_label: self.goal_label.clone(),
            policy: self.options.policy,
            seed: self.options.seed,
            max_steps: self.options.max_steps,
            success_distance_m: self.options.success_distance_m as f32,
            camera: self.intrinsics(),
            agent_radius_m: self.agent.radius_m as f32,
            camera_height_m: self.agent.camera_height_m as f32,
            forward_step_m: self.agent.forward_step_m as f32,
            turn_rad: self.agent.turn_deg.to_radians() as f32,
            grid: GridSpec {
                size_cells: m.size_cells,
                cell_m: m.cell_m as f32,
            },
            integrate: IntegrateParams {
                min_depth_m: m.min_depth_m as f32,
                max_depth_m: m.max_depth_m as f32,
                obstacle_min_height_m: m.obstacle_min_height_m as f32,
                obstacle_max_height_m: self.agent.height_m as f32,
                floor_tolerance_m: m.floor_tolerance_m as f32,
                pixel_stride: m.pixel_stride,
            },
            lift: LiftParams {
                min_depth_m: cfg.perception.detection_min_depth_m as f32,
                max_depth_m: cfg.perception.detection_max_depth_m as f32,
                ..LiftParams::default()
            },
            min_frontier_cells: n.min_frontier_cells,
            min_frontier_distance_m: n.min_frontier_distance_m as f32,
            look_around: n.look_around,
            lookahead_m: n.lookahead_m as f32,
            heading_tolerance_rad: n.heading_tolerance_deg.to_radians() as f32,
            collision_threshold_m: n.collision_threshold_m as f32,
            goal_min_observations: n.goal_min_observations,
            goal_min_score: n.goal_min_score as f32,
            credibility_threshold: n.credibility_threshold as f32,
            max_verify_observations: n.max_verify_observations,
            reperception_min_views: n.reperception_min_views,
            frontier_travel_weight: n.frontier_travel_weight as f32,
            frontier_room_weight: n.frontier_room_weight as f32,
            graph: cfg.graph.clone(),
            // Validated at start-up; the default is the planner's solver anyway.
            fmm_solver: FmmSolver::parse(&m.planner).unwrap_or_default(),
        }
    }

    /// The options as the contract reports them.
    pub fn wire_options(&self) -> sgnav_client::wire::OptionsSpec {
        let o = &self.options;
        sgnav_client::wire::OptionsSpec {
            policy: o.policy.as_str().to_string(),
            reasoner: o.reasoner.as_str().to_string(),
            seed: o.seed,
            max_steps: o.max_steps,
            success_distance_m: o.success_distance_m,
            sync_llm: o.sync_llm,
        }
    }

    pub fn intrinsics(&self) -> Intrinsics {
        Intrinsics {
            width: self.camera.width,
            height: self.camera.height,
            fx: self.camera.fx as f32,
            fy: self.camera.fy as f32,
            cx: self.camera.cx as f32,
            cy: self.camera.cy as f32,
        }
    }
}

fn positive(field: &'static str, v: f64) -> Result<f64, SpecError> {
    if v.is_finite() && v > 0.0 {
        Ok(v)
    } else {
        Err(invalid(
            field,
            format!("must be a positive finite number, got {v}"),
        ))
    }
}

fn resolve_camera(c: &CameraRequest) -> Result<CameraSpec, SpecError> {
    for (field, side) in [("camera.width", c.width), ("camera.height", c.height)] {
        if side == 0 || side > MAX_CAMERA_SIDE {
            return Err(invalid(
                field,
                format!("must be within 1..={MAX_CAMERA_SIDE}, got {side}"),
            ));
        }
    }
    let w = f64::from(c.width);
    let h = f64::from(c.height);
    match (c.fx, c.fy, c.hfov_deg) {
        (Some(fx), fy, None) => {
            let fx = positive("camera.fx", fx)?;
            let fy = positive("camera.fy", fy.unwrap_or(fx))?;
            let cx = c.cx.unwrap_or((w - 1.0) / 2.0);
            let cy = c.cy.unwrap_or((h - 1.0) / 2.0);
            if !(cx.is_finite() && (0.0..w).contains(&cx)) {
                return Err(invalid(
                    "camera.cx",
                    format!("must lie inside the image, got {cx}"),
                ));
            }
            if !(cy.is_finite() && (0.0..h).contains(&cy)) {
                return Err(invalid(
                    "camera.cy",
                    format!("must lie inside the image, got {cy}"),
                ));
            }
            Ok(CameraSpec {
                width: c.width,
                height: c.height,
                fx,
                fy,
                cx,
                cy,
            })
        }
        (None, None, Some(hfov)) => {
            if !(hfov.is_finite() && hfov > 1.0 && hfov < 179.0) {
                return Err(invalid(
                    "camera.hfov_deg",
                    format!("must be within (1, 179) degrees, got {hfov}"),
                ));
            }
            if c.cx.is_some() || c.cy.is_some() {
                return Err(invalid(
                    "camera",
                    "give either fx/fy/cx/cy or hfov_deg, not both",
                ));
            }
            let k = Intrinsics::from_hfov(c.width, c.height, hfov.to_radians() as f32);
            Ok(CameraSpec {
                width: c.width,
                height: c.height,
                fx: f64::from(k.fx),
                fy: f64::from(k.fy),
                cx: f64::from(k.cx),
                cy: f64::from(k.cy),
            })
        }
        (None, None, None) => Err(invalid(
            "camera",
            "needs fx (and optionally fy, cx, cy) or hfov_deg",
        )),
        _ => Err(invalid(
            "camera",
            "give either fx/fy/cx/cy or hfov_deg, not both",
        )),
    }
}

fn resolve_agent(a: Option<&AgentRequest>, cfg: &Config) -> Result<AgentSpec, SpecError> {
    let d = &cfg.agent;
    let a = a.cloned().unwrap_or_default();
    let spec = AgentSpec {
        height_m: positive("agent.height_m", a.height_m.unwrap_or(d.height_m))?,
        radius_m: positive("agent.radius_m", a.radius_m.unwrap_or(d.radius_m))?,
        forward_step_m: positive(
            "agent.forward_step_m",
            a.forward_step_m.unwrap_or(d.forward_step_m),
        )?,
        turn_deg: positive("agent.turn_deg", a.turn_deg.unwrap_or(d.turn_deg))?,
        camera_height_m: positive(
            "agent.camera_height_m",
            a.camera_height_m.unwrap_or(d.camera_height_m),
        )?,
    };
    if spec.radius_m > 2.0 {
        return Err(invalid("agent.radius_m", "must be at most 2 m"));
    }
    if spec.height_m > 5.0 || spec.camera_height_m > 5.0 {
        return Err(invalid("agent.height_m", "heights must be at most 5 m"));
    }
    if spec.height_m <= cfg.map.obstacle_min_height_m {
        return Err(invalid(
            "agent.height_m",
            format!(
                "must be above the obstacle floor band ({} m)",
                cfg.map.obstacle_min_height_m
            ),
        ));
    }
    if spec.forward_step_m > 2.0 {
        return Err(invalid("agent.forward_step_m", "must be at most 2 m"));
    }
    // The controller weighs every heading a whole number of turns away within half a
    // circle, so a turn much below a degree makes one decision take unbounded time.
    if !(MIN_TURN_DEG..180.0).contains(&spec.turn_deg) {
        return Err(invalid(
            "agent.turn_deg",
            format!(
                "must be within [{MIN_TURN_DEG}, 180) degrees, got {}",
                spec.turn_deg
            ),
        ));
    }
    Ok(spec)
}

fn resolve_options(
    o: Option<&OptionsRequest>,
    cfg: &Config,
    llm_available: bool,
) -> Result<OptionsSpec, SpecError> {
    let o = o.cloned().unwrap_or_default();
    let policy_name = o.policy.as_deref().unwrap_or(&cfg.navigation.policy);
    let policy = Policy::parse(policy_name)
        .and_then(Policy::ensure_available)
        .map_err(|e| option_error("options.policy", e))?;
    let reasoner_name = o.reasoner.as_deref().unwrap_or(&cfg.navigation.reasoner);
    let reasoner = Reasoner::parse(reasoner_name)
        .and_then(|r| r.ensure_available(llm_available))
        .map_err(|e| option_error("options.reasoner", e))?;
    let sync_llm = o.sync_llm.unwrap_or(false);
    if sync_llm && reasoner != Reasoner::Llm {
        return Err(invalid("options.sync_llm", "only applies to reasoner llm"));
    }
    let max_steps = o.max_steps.unwrap_or(cfg.navigation.max_steps);
    if max_steps == 0 || max_steps > 100_000 {
        return Err(invalid("options.max_steps", "must be within 1..=100000"));
    }
    let success_distance_m = positive(
        "options.success_distance_m",
        o.success_distance_m
            .unwrap_or(cfg.navigation.success_distance_m),
    )?;
    Ok(OptionsSpec {
        policy,
        reasoner,
        seed: o.seed.unwrap_or(0),
        max_steps,
        success_distance_m,
        sync_llm,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn req() -> CreateSessionRequest {
        CreateSessionRequest {
            goal: "a Toilet".into(),
            camera: CameraRequest {
                width: 640,
                height: 480,
                hfov_deg: Some(79.0),
                ..Default::default()
            },
            agent: None,
            options: None,
        }
    }

    #[test]
    fn resolves_defaults() {
        let s = SessionSpec::resolve(&req(), &Config::default()).unwrap();
        assert_eq!(s.goal_label, "toilet");
        assert_eq!(s.options.policy, Policy::Fbe);
        assert!((s.camera.cx - 319.5).abs() < 1e-9);
        assert_eq!(s.agent.radius_m, 0.18);
    }

    #[test]
    fn planner_solver_reaches_the_navigator() {
        let mut cfg = Config::default();
        let s = SessionSpec::resolve(&req(), &cfg).unwrap();
        assert_eq!(s.nav_params(&cfg).fmm_solver, FmmSolver::Bucketed);
        cfg.map.planner = "exact".into();
        assert_eq!(s.nav_params(&cfg).fmm_solver, FmmSolver::Exact);
    }

    #[test]
    fn rejects_bad_values() {
        let mut r = req();
        r.camera.hfov_deg = Some(f64::NAN);
        assert_eq!(
            SessionSpec::resolve(&r, &Config::default())
                .unwrap_err()
                .field,
            "camera.hfov_deg"
        );
        let mut r = req();
        r.goal = "   ".into();
        assert_eq!(
            SessionSpec::resolve(&r, &Config::default())
                .unwrap_err()
                .field,
            "goal"
        );
        let mut r = req();
        r.options = Some(OptionsRequest {
            reasoner: Some("llm".into()),
            ..Default::default()
        });
        let e = SessionSpec::resolve(&r, &Config::default()).unwrap_err();
        assert!(e.unsupported);
        for turn_deg in [1e-300, 0.5, 180.0] {
            let mut r = req();
            r.agent = Some(AgentRequest {
                turn_deg: Some(turn_deg),
                ..Default::default()
            });
            assert_eq!(
                SessionSpec::resolve(&r, &Config::default())
                    .unwrap_err()
                    .field,
                "agent.turn_deg",
                "{turn_deg}"
            );
        }
        let mut r = req();
        r.camera.fx = Some(500.0);
        assert_eq!(
            SessionSpec::resolve(&r, &Config::default())
                .unwrap_err()
                .field,
            "camera"
        );
    }

    #[test]
    fn labels_normalise() {
        assert_eq!(normalize_label("  The  Potted Plant "), "potted plant");
        assert_eq!(normalize_label("a"), "a");
        assert_eq!(normalize_label("TV"), "tv");
    }
}
