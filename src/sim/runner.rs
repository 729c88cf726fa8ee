//! `sgnav sim`: plays the robot for many episodes at once against a running sgnav (or
//! one started in-process), through the public API only, and reports the metrics.

use super::client::{
    Answer, DetectionPayload, EpisodeChannel, FramePayload, NavClient, SessionParams, Transport,
};
use super::detector::{DetectorConfig, NoisyDetector, add_depth_noise};
use super::episode::{AGENT_RADIUS_M, Episode, HouseEnv};
use super::house::{ComposeConfig, compose_scene_file};
use super::metrics::{EpisodeResult, soft_spl, spl};
use super::procthor::load_rooms;
use super::report;
use super::scene::{House, SceneFile};
use crate::geom::{Intrinsics, Pose, wrap_angle_rad};
use crate::mapping::{BoolMask, DistanceField};
use crate::navigation::Policy;
use crate::perception::encode_rle;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use std::io::IsTerminal;
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

/// Where `scripts/fetch_scenes.sh` puts the ProcTHOR metadata.
pub const DEFAULT_PROCTHOR_METADATA: &str = ".cache/procthor/ai2thor-object-metadata.json";
pub const ORACLE: &str = "oracle";

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum Suite {
    /// 2 houses x 2 episodes: a quick end-to-end check.
    Smoke,
    /// 20 houses x 10 episodes.
    Standard,
}

impl Suite {
    fn size(self) -> (usize, usize) {
        match self {
            Self::Smoke => (2, 2),
            Self::Standard => (20, 10),
        }
    }
}

#[derive(Debug, Clone, clap::Args, Serialize)]
pub struct SimArgs {
    #[arg(long, value_enum, default_value_t = Suite::Smoke)]
    pub suite: Suite,
    /// Comma-separated: fbe, random-frontier, sgnav-no-rp, sgnav, oracle.
    #[arg(long, default_value = "fbe,random-frontier", value_delimiter = ',')]
    pub policies: Vec<String>,
    /// A running sgnav (e.g. http://127.0.0.1:8080); without it one is started in-process.
    #[arg(long)]
    pub server: Option<String>,
    #[arg(long, value_enum, default_value_t = Transport::Http)]
    pub transport: Transport,
    /// Episodes run at once (each is its own session).
    #[arg(long, default_value_t = 8)]
    pub concurrency: usize,
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Camera resolution; 640x480 is the paper's, 160x120 keeps runs fast on a CPU.
    #[arg(long, default_value_t = 160)]
    pub width: u32,
    #[arg(long, default_value_t = 120)]
    pub height: u32,
    #[arg(long, default_value_t = 79.0)]
    pub hfov_deg: f64,
    #[arg(long, default_value_t = 500)]
    pub max_steps: u32,
    #[arg(long, default_value_t = 1.0)]
    pub success_distance_m: f64,
    /// Houses from a scene file (see `sgnav::sim::scene`) instead of composed ProcTHOR rooms.
    #[arg(long)]
    pub scenes: Option<PathBuf>,
    #[arg(long, default_value = DEFAULT_PROCTHOR_METADATA)]
    pub procthor: PathBuf,
    /// Where the converted-room cache lives.
    #[arg(long, default_value = ".cache/sgnav")]
    pub cache_dir: PathBuf,
    /// Detector settings as JSON (fields of DetectorConfig; missing ones keep defaults).
    #[arg(long)]
    pub detector: Option<String>,
    /// Multiplicative depth noise, standard deviation per metre.
    #[arg(long, default_value_t = 0.01)]
    pub depth_noise: f32,
    #[arg(long, default_value = "results")]
    pub out: PathBuf,
    /// Instead of ObjectNav episodes: explore each house fully (a goal that is never there)
    /// with `fbe` and score the service's scene graph against the house's objects.
    #[arg(long)]
    pub graph_eval: bool,
    /// Save the service's final map (map.png) of every episode whose id matches this prefix.
    #[arg(long)]
    pub save_maps: Option<String>,
    /// Write the houses used to this scene file.
    #[arg(long)]
    pub export_scenes: Option<PathBuf>,
    /// Who answers the scene-graph policies' questions: `embedded` or `llm`.
    #[arg(long, default_value = "embedded")]
    pub reasoner: String,
    /// With `--reasoner llm`: every frame waits for all its LLM answers (reproducible).
    #[arg(long)]
    pub sync_llm: bool,
    /// The in-process server's LLM endpoint (ignored with --server).
    #[command(flatten)]
    pub llm: LlmEndpointArgs,
    #[arg(long)]
    pub quiet: bool,
}

/// One OpenAI-compatible endpoint named on the command line (`sgnav sim`, `sgnav bench`).
#[derive(Debug, Clone, clap::Args, Serialize)]
pub struct LlmEndpointArgs {
    /// OpenAI-compatible endpoint, e.g. http://127.0.0.1:8000/v1.
    #[arg(long)]
    pub llm_url: Option<String>,
    #[arg(long, default_value = "default")]
    pub llm_model: String,
    /// Structured-output dialect: json_schema, json_object (llama-cpp-python's server) or
    /// none.
    #[arg(long, default_value = "json_schema")]
    pub llm_dialect: String,
}

/// What was run, recorded in results.json so a run can be repeated exactly.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct RunConfig {
    pub suite: Suite,
    pub policies: Vec<String>,
    pub transport: Transport,
    pub seed: u64,
    pub width: u32,
    pub height: u32,
    pub hfov_deg: f64,
    pub max_steps: u32,
    pub success_distance_m: f64,
    pub scene_source: String,
    pub houses: Vec<String>,
    pub episodes_per_house: usize,
    pub detector: DetectorConfig,
    pub depth_noise_sigma_m_per_m: f32,
    #[serde(default = "default_reasoner")]
    pub reasoner: String,
    #[serde(default)]
    pub sync_llm: bool,
}

fn default_reasoner() -> String {
    "embedded".to_string()
}

/// Rejects a policy list before anything runs, so an ablation never silently measures
/// something else.
pub fn check_policies(policies: &[String]) -> anyhow::Result<()> {
    if policies.is_empty() {
        anyhow::bail!("--policies is empty");
    }
    for p in policies {
        if p == ORACLE {
            continue;
        }
        Policy::parse(p)
            .and_then(Policy::ensure_available)
            .map_err(|e| anyhow::anyhow!("--policies: {e}"))?;
    }
    Ok(())
}

fn load_houses(args: &SimArgs, count: usize) -> anyhow::Result<(Vec<House>, String)> {
    if let Some(path) = &args.scenes {
        let file = SceneFile::load(path)?;
        let houses: Vec<House> = file.houses.into_iter().take(count).collect();
        if houses.is_empty() {
            anyhow::bail!("{} holds no houses", path.display());
        }
        return Ok((houses, format!("scene file {}", path.display())));
    }
    if !args.procthor.exists() {
        anyhow::bail!(
            "ProcTHOR metadata not found at {}; run `bash scripts/fetch_scenes.sh` (downloads the `procthor` wheel from PyPI) or pass --scenes FILE",
            args.procthor.display()
        );
    }
    let loaded = load_rooms(&args.procthor, Some(&args.cache_dir))?;
    let file = compose_scene_file(&loaded.rooms, args.seed, count, &ComposeConfig::default())?;
    Ok((
        file.houses,
        format!("procthor rooms composed from seed {}", args.seed),
    ))
}

struct Progress {
    total: usize,
    done: AtomicUsize,
    tty: bool,
    quiet: bool,
    started: Instant,
}

impl Progress {
    fn tick(&self) {
        let done = self.done.fetch_add(1, Ordering::SeqCst) + 1;
        if self.quiet {
            return;
        }
        let width = 30;
        let filled = done * width / self.total.max(1);
        let bar = format!("[{}{}]", "=".repeat(filled), " ".repeat(width - filled));
        let line = format!(
            "{bar} {done}/{} episodes, {:.0} s",
            self.total,
            self.started.elapsed().as_secs_f64()
        );
        if self.tty {
            eprint!("\r{line}");
            if done == self.total {
                eprintln!();
            }
        } else if done == self.total || done.is_multiple_of((self.total / 10).max(1)) {
            eprintln!("{line}");
        }
    }
}

pub async fn run(args: SimArgs) -> anyhow::Result<()> {
    check_policies(&args.policies)?;
    if args.concurrency == 0 {
        anyhow::bail!("--concurrency must be at least 1");
    }
    let detector: DetectorConfig = match &args.detector {
        Some(json) => serde_json::from_str(json).map_err(|e| anyhow::anyhow!("--detector: {e}"))?,
        None => DetectorConfig::default(),
    };
    detector.validate()?;
    let (n_houses, per_house) = args.suite.size();
    let started = Instant::now();
    let (houses, scene_source) = {
        let a = args.clone();
        tokio::task::spawn_blocking(move || load_houses(&a, n_houses)).await??
    };
    if let Some(path) = &args.export_scenes {
        SceneFile {
            version: super::scene::SCENE_FORMAT_VERSION,
            houses: houses.clone(),
        }
        .save(path)?;
    }
    let seed = args.seed;
    let success_m = args.success_distance_m;
    let envs: Vec<(Arc<HouseEnv>, Vec<Episode>)> = tokio::task::spawn_blocking(move || {
        houses
            .into_iter()
            .enumerate()
            .map(|(i, h)| {
                let env = HouseEnv::new(h)?;
                let eps =
                    env.sample_episodes(per_house, seed.wrapping_add(7919 * i as u64), success_m);
                Ok((Arc::new(env), eps))
            })
            .collect::<Result<Vec<_>, super::scene::SceneError>>()
    })
    .await??;
    let config = RunConfig {
        suite: args.suite,
        policies: args.policies.clone(),
        transport: args.transport,
        seed,
        width: args.width,
        height: args.height,
        hfov_deg: args.hfov_deg,
        max_steps: args.max_steps,
        success_distance_m: success_m,
        scene_source,
        houses: envs.iter().map(|(e, _)| e.house.id.clone()).collect(),
        episodes_per_house: per_house,
        detector: detector.clone(),
        depth_noise_sigma_m_per_m: args.depth_noise,
        reasoner: args.reasoner.clone(),
        sync_llm: args.sync_llm,
    };
    if !args.quiet {
        eprintln!(
            "sgnav sim: {} houses, {} episodes, policies {:?}, {}x{} camera, detector {}",
            envs.len(),
            envs.iter().map(|(_, e)| e.len()).sum::<usize>(),
            args.policies,
            args.width,
            args.height,
            serde_json::to_string(&detector).unwrap_or_default()
        );
    }

    // The service: the given one, or our own on a free loopback port.
    let mut own_server = None;
    let base = match &args.server {
        Some(url) => url.clone(),
        None => {
            let mut cfg = crate::config::Config::default();
            cfg.server.listen = "127.0.0.1:0".to_string();
            cfg.session.max_sessions = args.concurrency * 2 + 16;
            if let Some(url) = &args.llm.llm_url {
                cfg.llm.endpoints = vec![llm_endpoint(
                    url,
                    &args.llm.llm_model,
                    &args.llm.llm_dialect,
                )?];
            }
            let cfg = Arc::new(cfg);
            let (listener, addr) = crate::api::bind(&cfg).await?;
            let (tx, rx) = tokio::sync::oneshot::channel::<()>();
            let handle = tokio::spawn(crate::api::serve(cfg, listener, async move {
                let _ = rx.await;
            }));
            own_server = Some((tx, handle));
            format!("http://{addr}")
        }
    };
    let client = NavClient::connect(args.transport, &base).await?;
    if args.graph_eval {
        // Goal hallucinations would end the exploration early and are not what is measured.
        let mut no_false_goals = detector.clone();
        no_false_goals.false_positive_rate = 0.0;
        let sim = Arc::new(sim_settings(&args, &no_false_goals));
        let report = super::graph_eval::run(&client, &envs, &sim).await?;
        std::fs::create_dir_all(&args.out)?;
        std::fs::write(
            args.out.join("graph_eval.json"),
            serde_json::to_string_pretty(&report)?,
        )?;
        println!("{}", super::graph_eval::markdown(&report));
        if let Some((tx, handle)) = own_server {
            let _ = tx.send(());
            handle.await??;
        }
        return Ok(());
    }

    let jobs: Vec<(String, Arc<HouseEnv>, Episode)> = args
        .policies
        .iter()
        .flat_map(|p| {
            envs.iter().flat_map(move |(env, eps)| {
                eps.iter().map(move |e| (p.clone(), env.clone(), e.clone()))
            })
        })
        .collect();
    let progress = Arc::new(Progress {
        total: jobs.len(),
        done: AtomicUsize::new(0),
        tty: std::io::stderr().is_terminal(),
        quiet: args.quiet,
        started: Instant::now(),
    });
    let permits = Arc::new(tokio::sync::Semaphore::new(args.concurrency));
    let sim = Arc::new(sim_settings(&args, &detector));
    let mut tasks = Vec::new();
    for (policy, env, ep) in jobs {
        let permits = permits.clone();
        let client = client.clone();
        let progress = progress.clone();
        let sim = sim.clone();
        tasks.push(tokio::spawn(async move {
            let _permit = permits.acquire_owned().await;
            let r = if policy == ORACLE {
                let (env, ep, sim) = (env.clone(), ep.clone(), sim.clone());
                tokio::task::spawn_blocking(move || run_oracle(&env, &ep, &sim))
                    .await
                    .map_err(anyhow::Error::from)
            } else {
                run_episode(&client, env, ep, &policy, &sim).await
            };
            progress.tick();
            r
        }));
    }
    let mut results = Vec::new();
    for t in tasks {
        results.push(t.await??);
    }
    if let Some((tx, handle)) = own_server {
        let _ = tx.send(());
        handle.await??;
    }
    let wall_s = started.elapsed().as_secs_f64();
    let summary = report::write_all(&args.out, &config, &results, &envs, wall_s)?;
    if !args.quiet {
        println!("{summary}");
        println!("wrote {}", args.out.display());
    }
    Ok(())
}

/// An endpoint from the command line's `--llm-*` flags.
pub fn llm_endpoint(
    url: &str,
    model: &str,
    dialect: &str,
) -> anyhow::Result<crate::llm::EndpointConfig> {
    let dialect = match dialect {
        "json_schema" => crate::llm::Dialect::JsonSchema,
        "json_object" => crate::llm::Dialect::JsonObject,
        "none" => crate::llm::Dialect::None,
        other => {
            anyhow::bail!("--llm-dialect {other:?}: expected json_schema, json_object or none")
        }
    };
    Ok(crate::llm::EndpointConfig {
        name: Some("cli".to_string()),
        base_url: url.to_string(),
        model: model.to_string(),
        api_key: None,
        dialect,
        max_concurrent: 2,
    })
}

fn sim_settings(args: &SimArgs, detector: &DetectorConfig) -> EpisodeSettings {
    EpisodeSettings {
        reasoner: args.reasoner.clone(),
        sync_llm: args.sync_llm,
        save_maps: args.save_maps.clone(),
        out: Some(args.out.clone()),
        width: args.width,
        height: args.height,
        hfov_deg: args.hfov_deg,
        max_steps: args.max_steps,
        success_m: args.success_distance_m,
        detector: detector.clone(),
        depth_noise: args.depth_noise,
    }
}

pub struct EpisodeSettings {
    pub reasoner: String,
    pub sync_llm: bool,
    pub save_maps: Option<String>,
    pub out: Option<PathBuf>,
    pub width: u32,
    pub height: u32,
    pub hfov_deg: f64,
    pub max_steps: u32,
    pub success_m: f64,
    pub detector: DetectorConfig,
    pub depth_noise: f32,
}

impl EpisodeSettings {
    fn intrinsics(&self) -> Intrinsics {
        Intrinsics::from_hfov(self.width, self.height, self.hfov_deg.to_radians() as f32)
    }
}

const CAMERA_HEIGHT_M: f32 = 0.88;
const STEP_M: f64 = 0.25;
const TURN_RAD: f64 = std::f64::consts::PI / 6.0;

#[derive(Debug, Clone, Copy)]
struct Agent {
    xy: [f64; 2],
    yaw: f64,
}

impl Agent {
    fn pose(&self) -> Pose {
        Pose::horizontal(
            [self.xy[0] as f32, self.xy[1] as f32, CAMERA_HEIGHT_M],
            self.yaw as f32,
        )
    }

    /// Executes an action against the ground truth; true when a forward step was blocked.
    fn apply(&mut self, action: &str, env: &HouseEnv, path_m: &mut f64) -> bool {
        self.apply_hit(action, env, path_m).is_some()
    }

    /// Like [`Agent::apply`], naming what blocked a forward step ("wall" or a category).
    fn apply_hit(&mut self, action: &str, env: &HouseEnv, path_m: &mut f64) -> Option<String> {
        match action {
            "move_forward" => {
                let (s, c) = self.yaw.sin_cos();
                let next = [self.xy[0] + STEP_M * c, self.xy[1] + STEP_M * s];
                let clear = (1..=5).all(|i| {
                    let t = STEP_M * f64::from(i) / 5.0;
                    env.free_at([self.xy[0] + t * c, self.xy[1] + t * s])
                });
                if !clear {
                    return Some(env.what_blocks(next, AGENT_RADIUS_M));
                }
                self.xy = next;
                *path_m += STEP_M;
            }
            "turn_left" => self.yaw = f64::from(wrap_angle_rad((self.yaw + TURN_RAD) as f32)),
            "turn_right" => self.yaw = f64::from(wrap_angle_rad((self.yaw - TURN_RAD) as f32)),
            _ => {}
        }
        None
    }
}

fn render_frame(
    env: &HouseEnv,
    agent: Agent,
    seq: u64,
    det: &mut NoisyDetector,
    rng: &mut ChaCha8Rng,
    sim: &EpisodeSettings,
    goal: &str,
) -> FramePayload {
    let k = sim.intrinsics();
    let pose = agent.pose();
    let mut view = env.renderer.render(&pose, &k);
    let detections = det
        .detect(&view, &env.house, goal, seq)
        .into_iter()
        .map(|d| DetectionPayload {
            rle_counts: encode_rle(&d.mask_rowmajor, view.height, view.width).counts,
            label: d.label,
            score: d.score,
            bbox: d.bbox,
        })
        .collect();
    add_depth_noise(&mut view.depth_m, sim.depth_noise, rng);
    let p = pose.position();
    FramePayload {
        seq,
        position: [f64::from(p.x), f64::from(p.y), f64::from(p.z)],
        orientation_xyzw: pose.orientation_xyzw().map(f64::from),
        width: view.width,
        height: view.height,
        depth_f32_le: crate::perception::encode_f32_m(&view.depth_m),
        detections,
    }
}

/// The heading among whole turns that is closest to `desired` and whose step is free:
/// forward when that is the current heading (or within 16° of `desired`), else a turn.
fn oracle_action(env: &HouseEnv, agent: Agent, desired: f64) -> &'static str {
    let step_clear = |yaw: f64| {
        let (s, c) = yaw.sin_cos();
        (1..=5).all(|i| {
            let t = STEP_M * f64::from(i) / 5.0;
            env.free_at([agent.xy[0] + t * c, agent.xy[1] + t * s])
        })
    };
    let err_of = |yaw: f64| f64::from(wrap_angle_rad((yaw - desired) as f32)).abs();
    if err_of(agent.yaw) <= 16f64.to_radians() && step_clear(agent.yaw) {
        return "move_forward";
    }
    let mut best: Option<(i32, f64)> = None;
    for k in -6i32..=6 {
        let yaw = agent.yaw + f64::from(k) * TURN_RAD;
        let err = err_of(yaw);
        if err > std::f64::consts::FRAC_PI_2 + 1e-6 || !step_clear(yaw) {
            continue;
        }
        let cost = err + 1e-3 * f64::from(k.unsigned_abs());
        if best.is_none_or(|(_, c)| cost < c) {
            best = Some((k, cost));
        }
    }
    match best {
        Some((0, _)) => "move_forward",
        Some((k, _)) if k > 0 => "turn_left",
        Some(_) => "turn_right",
        None if f64::from(wrap_angle_rad((desired - agent.yaw) as f32)) > 0.0 => "turn_left",
        None => "turn_right",
    }
}

fn finish(
    env: &HouseEnv,
    ep: &Episode,
    policy: &str,
    sim: &EpisodeSettings,
    o: Outcome,
) -> EpisodeResult {
    let final_distance_m = env
        .distance_to_category_m(&ep.goal, o.agent.xy)
        .unwrap_or(f64::INFINITY);
    let success = o.stop_called && final_distance_m <= sim.success_m;
    let viewpoints = env.viewpoints(&ep.goal, sim.success_m);
    let final_geodesic_m = if final_distance_m <= sim.success_m {
        0.0
    } else {
        env.geodesic_to(o.agent.xy, &viewpoints)
            .unwrap_or(ep.optimal_m)
    };
    EpisodeResult {
        episode: ep.clone(),
        policy: policy.to_string(),
        success,
        spl: spl(success, ep.optimal_m, o.path_m),
        soft_spl: soft_spl(ep.optimal_m, final_geodesic_m, ep.optimal_m, o.path_m),
        steps: o.steps,
        path_length_m: o.path_m,
        final_geodesic_m,
        final_distance_m,
        stop_called: o.stop_called,
        false_positive_stop: o.stop_called
            && !success
            && o.last.as_ref().is_some_and(|a| a.target_kind == "object"),
        collisions: o.collisions,
        collided_with: o.hits,
        service_ms: o.service_ms,
        service_errors: o.service_errors,
        end_reason: o.end_reason,
        trajectory: o.trajectory,
        reasoner_traffic: o.traffic,
    }
}

impl Outcome {
    /// At the episode's start pose, nothing done yet.
    fn start(ep: &Episode, max_steps: u32) -> Self {
        Self {
            agent: Agent {
                xy: ep.start_xy_m,
                yaw: ep.start_yaw_rad,
            },
            steps: 0,
            path_m: 0.0,
            stop_called: false,
            collisions: 0,
            service_errors: 0,
            end_reason: format!("step budget of {max_steps} used"),
            trajectory: vec![ep.start_xy_m],
            last: None,
            hits: Vec::new(),
            service_ms: Vec::new(),
            traffic: None,
        }
    }
}

struct Outcome {
    agent: Agent,
    steps: u32,
    path_m: f64,
    stop_called: bool,
    collisions: u32,
    service_errors: u32,
    end_reason: String,
    trajectory: Vec<[f64; 2]>,
    last: Option<Answer>,
    hits: Vec<String>,
    /// `[map, plan, total]` milliseconds the service reported, per frame.
    service_ms: Vec<[f64; 3]>,
    traffic: Option<super::client::ReasonerTraffic>,
}

async fn run_episode(
    client: &NavClient,
    env: Arc<HouseEnv>,
    ep: Episode,
    policy: &str,
    sim: &Arc<EpisodeSettings>,
) -> anyhow::Result<EpisodeResult> {
    run_episode_with(client, env, ep, policy, sim, false)
        .await
        .map(|(r, _)| r)
}

/// Graph nodes as `(kind, label, position)`.
pub type GraphNodes = Vec<(String, String, [f64; 3])>;

/// Plays one episode; with `want_graph`, also returns the service's final graph nodes.
pub(crate) async fn run_episode_with(
    client: &NavClient,
    env: Arc<HouseEnv>,
    ep: Episode,
    policy: &str,
    sim: &Arc<EpisodeSettings>,
    want_graph: bool,
) -> anyhow::Result<(EpisodeResult, Option<GraphNodes>)> {
    let id = client
        .create_session(&SessionParams {
            goal: &ep.goal,
            width: sim.width,
            height: sim.height,
            hfov_deg: sim.hfov_deg,
            policy,
            seed: ep.seed,
            max_steps: sim.max_steps,
            success_distance_m: sim.success_m,
            reasoner: &sim.reasoner,
            sync_llm: sim.sync_llm,
        })
        .await?;
    let mut channel: EpisodeChannel = client.channel(&id).await?;
    let mut o = Outcome::start(&ep, sim.max_steps);
    let mut detector = NoisyDetector::new(sim.detector.clone(), ep.seed)?;
    let mut rng = ChaCha8Rng::seed_from_u64(ep.seed ^ 0x005e_ed0f_de97);
    for seq in 1..=u64::from(sim.max_steps) {
        let (e, s, agent, goal) = (env.clone(), sim.clone(), o.agent, ep.goal.clone());
        let (frame, d, r) = tokio::task::spawn_blocking(move || {
            let f = render_frame(&e, agent, seq, &mut detector, &mut rng, &s, &goal);
            (f, detector, rng)
        })
        .await?;
        detector = d;
        rng = r;
        let answer = match channel.submit(frame).await {
            Ok(a) => a,
            Err(e) => {
                o.service_errors += 1;
                o.end_reason = format!("service error: {e}");
                break;
            }
        };
        o.steps += 1;
        o.service_ms
            .push([answer.map_ms, answer.plan_ms, answer.total_ms]);
        if answer.action == "stop" {
            o.stop_called = true;
            o.end_reason = answer.summary.clone();
            o.last = Some(answer);
            break;
        }
        if let Some(hit) = o.agent.apply_hit(&answer.action, &env, &mut o.path_m) {
            o.collisions += 1;
            o.hits.push(hit);
        }
        o.trajectory.push(o.agent.xy);
        o.last = Some(answer);
    }
    drop(channel);
    if let Some(prefix) = &sim.save_maps
        && ep.id.starts_with(prefix.as_str())
        && let Some(dir) = &sim.out
    {
        // A map that cannot be fetched only costs the picture, not the episode.
        if let Ok(png) = client.map_png(&id).await {
            let _ = std::fs::create_dir_all(dir.join("service_maps"));
            let _ = std::fs::write(
                dir.join("service_maps")
                    .join(format!("{policy}_{}.png", ep.id)),
                png,
            );
        }
    }
    let graph = if want_graph {
        Some(client.graph_nodes(&id).await?)
    } else {
        None
    };
    if sim.reasoner == "llm" {
        o.traffic = client.reasoner_traffic(&id).await?;
    }
    client.delete_session(&id).await;
    Ok((finish(&env, &ep, policy, sim, o), graph))
}

/// Knows where the goal is (sim-only): follows the ground-truth geodesic to the nearest goal
/// viewpoint with the same discrete actions and stops there. It bounds what planning alone
/// can reach under this action model and success criterion.
fn run_oracle(env: &HouseEnv, ep: &Episode, sim: &EpisodeSettings) -> EpisodeResult {
    let viewpoints = env.viewpoints(&ep.goal, sim.success_m - 0.15);
    let mut o = Outcome::start(ep, sim.max_steps);
    let Ok(mask) = BoolMask::new(
        env.grid.width,
        env.grid.height,
        env.grid.cell_m as f32,
        [env.grid.origin_m[0] as f32, env.grid.origin_m[1] as f32],
        env.grid.mask(),
    ) else {
        o.end_reason = "oracle: no ground-truth grid".to_string();
        return finish(env, ep, ORACLE, sim, o);
    };
    let mut path: Vec<[f32; 2]> = Vec::new();
    while o.steps < sim.max_steps {
        if env
            .distance_to_category_m(&ep.goal, o.agent.xy)
            .is_some_and(|d| d <= sim.success_m - 0.1)
        {
            o.stop_called = true;
            o.steps += 1;
            o.end_reason = "oracle: at the goal".to_string();
            break;
        }
        if path.is_empty() {
            let Some(source) = env.grid.world_to_cell(o.agent.xy) else {
                break;
            };
            let Ok(field) = DistanceField::compute(&mask, source, None) else {
                break;
            };
            let Some(&target) = viewpoints
                .iter()
                .filter(|&&(x, y)| field.distance_m(x, y).is_some())
                .min_by(|a, b| {
                    field
                        .distance_m(a.0, a.1)
                        .unwrap_or(f32::MAX)
                        .total_cmp(&field.distance_m(b.0, b.1).unwrap_or(f32::MAX))
                })
            else {
                o.end_reason = "oracle: goal unreachable".to_string();
                break;
            };
            path = crate::mapping::plan_path(&field, target, 0.25).unwrap_or_default();
            if path.is_empty() {
                break;
            }
        }
        let here = [o.agent.xy[0] as f32, o.agent.xy[1] as f32];
        let d2 = |p: &[f32; 2]| (p[0] - here[0]).powi(2) + (p[1] - here[1]).powi(2);
        // Progress along the path: aim beyond the closest waypoint, never back at the start.
        let closest = (0..path.len())
            .min_by(|&a, &b| d2(&path[a]).total_cmp(&d2(&path[b])))
            .unwrap_or(0);
        let aim = path[closest..]
            .iter()
            .find(|p| d2(p).sqrt() >= 0.4)
            .or(path.last())
            .copied()
            .unwrap_or(here);
        let desired = f64::from((aim[1] - here[1]).atan2(aim[0] - here[0]));
        let action = oracle_action(env, o.agent, desired);
        o.steps += 1;
        if o.agent.apply(action, env, &mut o.path_m) {
            o.collisions += 1;
            path.clear();
        }
        o.trajectory.push(o.agent.xy);
    }
    finish(env, ep, ORACLE, sim, o)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::scene::{Room, SceneObject, Wall};

    /// A 6 x 4 m room with a bed at its east end.
    fn one_room() -> HouseEnv {
        let corners = [[0.0, 0.0], [6.0, 0.0], [6.0, 4.0], [0.0, 4.0]];
        let walls = (0..4)
            .map(|i| Wall {
                from_m: corners[i],
                to_m: corners[(i + 1) % 4],
                height_m: 2.5,
                thickness_m: 0.1,
                doors: Vec::new(),
            })
            .collect();
        let house = House {
            id: "scripted".to_string(),
            rooms: vec![Room {
                id: "r0".to_string(),
                room_type: "bedroom".to_string(),
                floor_polygon_m: corners.to_vec(),
            }],
            walls,
            objects: vec![SceneObject {
                id: 1,
                category: "bed".to_string(),
                center_m: [5.0, 2.0, 0.3],
                half_extents_m: [0.9, 0.8, 0.3],
                yaw_rad: 0.0,
            }],
        };
        HouseEnv::new(house).unwrap()
    }

    fn settings() -> EpisodeSettings {
        EpisodeSettings {
            reasoner: "embedded".to_string(),
            sync_llm: false,
            save_maps: None,
            out: None,
            width: 16,
            height: 12,
            hfov_deg: 79.0,
            max_steps: 500,
            success_m: 1.0,
            detector: DetectorConfig::default(),
            depth_noise: 0.0,
        }
    }

    #[test]
    fn scripted_episode_success_and_spl_by_hand() {
        let env = one_room();
        let sim = settings();
        // Start at (1, 2) facing +x. The bed's footprint starts at x = 4.1, so the success
        // region starts at x = 3.1: the straight-line optimum is 2.1 m (the geodesic on a
        // 5 cm grid is within a cell of it).
        let viewpoints = env.viewpoints("bed", 1.0);
        let optimal = env.geodesic_to([1.0, 2.0], &viewpoints).unwrap();
        assert!((optimal - 2.1).abs() < 0.08, "optimal {optimal}");
        let ep = Episode {
            id: "scripted-00".into(),
            house_id: "scripted".into(),
            goal: "bed".into(),
            start_xy_m: [1.0, 2.0],
            start_yaw_rad: 0.0,
            optimal_m: optimal,
            seed: 1,
        };
        // A detour: turn left, one step, turn back right, then ten steps straight east.
        let script = [
            "turn_left",
            "turn_left",
            "turn_left",
            "move_forward",
            "turn_right",
            "turn_right",
            "turn_right",
        ];
        let mut o = Outcome {
            agent: Agent {
                xy: ep.start_xy_m,
                yaw: 0.0,
            },
            steps: 0,
            path_m: 0.0,
            stop_called: false,
            collisions: 0,
            service_errors: 0,
            end_reason: String::new(),
            trajectory: vec![ep.start_xy_m],
            last: None,
            hits: Vec::new(),
            service_ms: Vec::new(),
            traffic: None,
        };
        for a in script
            .iter()
            .chain(std::iter::repeat_n(&"move_forward", 10))
        {
            assert!(!o.agent.apply(a, &env, &mut o.path_m), "{a} collided");
            o.steps += 1;
        }
        o.stop_called = true;
        o.steps += 1;
        // 11 steps of 0.25 m: 2.75 m walked; now at x = 3.5, y = 2.25, 0.6 m from the bed.
        assert!((o.path_m - 2.75).abs() < 1e-9);
        assert!((o.agent.xy[0] - 3.5).abs() < 1e-6 && (o.agent.xy[1] - 2.25).abs() < 1e-6);
        let r = finish(&env, &ep, "scripted", &sim, o);
        assert!(r.success);
        assert!((r.final_distance_m - 0.6).abs() < 1e-6);
        assert!((r.spl - optimal / 2.75).abs() < 1e-9, "spl {}", r.spl);
        assert_eq!(r.final_geodesic_m, 0.0);
        assert!((r.soft_spl - optimal / 2.75).abs() < 1e-9);
        assert!(!r.false_positive_stop);
    }

    #[test]
    fn stopping_short_is_a_failure_with_partial_soft_spl() {
        let env = one_room();
        let sim = settings();
        let viewpoints = env.viewpoints("bed", 1.0);
        let optimal = env.geodesic_to([1.0, 2.0], &viewpoints).unwrap();
        let ep = Episode {
            id: "short-00".into(),
            house_id: "scripted".into(),
            goal: "bed".into(),
            start_xy_m: [1.0, 2.0],
            start_yaw_rad: 0.0,
            optimal_m: optimal,
            seed: 1,
        };
        let mut o = Outcome {
            agent: Agent {
                xy: ep.start_xy_m,
                yaw: 0.0,
            },
            steps: 0,
            path_m: 0.0,
            stop_called: true,
            collisions: 0,
            service_errors: 0,
            end_reason: String::new(),
            trajectory: vec![],
            hits: Vec::new(),
            service_ms: Vec::new(),
            traffic: None,
            last: Some(Answer {
                action: "stop".into(),
                mode: "done".into(),
                target_kind: "object".into(),
                summary: String::new(),
                map_ms: 0.0,
                plan_ms: 0.0,
                total_ms: 0.0,
            }),
        };
        for _ in 0..4 {
            o.agent.apply("move_forward", &env, &mut o.path_m);
        }
        let r = finish(&env, &ep, "scripted", &sim, o);
        // At x = 2: 2.1 m from the bed, 1.1 m of geodesic left; stopped at a believed goal.
        assert!(!r.success);
        assert_eq!(r.spl, 0.0);
        assert!((r.final_geodesic_m - (optimal - 1.0)).abs() < 0.08);
        let expected = (1.0 - r.final_geodesic_m / optimal) * (optimal / optimal.max(1.0));
        assert!((r.soft_spl - expected).abs() < 1e-9);
        assert!(r.false_positive_stop);
    }

    #[test]
    fn unknown_policies_are_rejected_up_front() {
        let e = check_policies(&["fbe".into(), "astar".into()])
            .unwrap_err()
            .to_string();
        assert!(e.contains("unknown policy"), "{e}");
        assert!(check_policies(&["teleport".into()]).is_err());
        assert!(check_policies(&["sgnav".into(), "sgnav-no-rp".into(), "oracle".into()]).is_ok());
    }
}
