//! `sgnav sim`: plays the robot for many episodes at once against a running sgnav (or
//! one started in-process), through the public API only, and reports the metrics.

use super::client::{NavClient, Transport};
use super::detector::{DetectorConfig, DetectorProfile};
use super::episode::{Episode, HouseEnv, SUCCESS_RULE};
use super::hallway::compose_hallway_scene_file;
use super::house::{ComposeConfig, compose_scene_file};
use super::metrics::{Aggregate, EpisodeResult};
use super::oracle::{ORACLE, run_oracle};
use super::play::{EpisodeSettings, run_episode};
use super::procthor::load_rooms;
use super::report;
use super::scene::{House, SceneFile};
use serde::{Deserialize, Serialize};
use sgnav_client::wire::POLICIES;
use std::future::Future;
use std::io::IsTerminal;
use std::path::PathBuf;
use std::pin::Pin;
use std::sync::Arc;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

/// Where `scripts/fetch_scenes.sh` puts the ProcTHOR metadata.
pub const DEFAULT_PROCTHOR_METADATA: &str = ".cache/procthor/ai2thor-object-metadata.json";

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum Suite {
    /// 2 houses x 2 episodes: a quick end-to-end check.
    Smoke,
    /// 20 houses x 10 episodes.
    Standard,
    /// 20 houses of 8 rooms or more along hallways x 10 episodes.
    Large,
}

impl Suite {
    fn size(self) -> (usize, usize) {
        match self {
            Self::Smoke => (2, 2),
            Self::Standard | Self::Large => (20, 10),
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
    /// Several seeds, comma-separated (overrides --seed): the suite is run once per seed
    /// (houses and episodes drawn from it) and every metric reported as mean ± spread.
    #[arg(long, value_delimiter = ',')]
    pub seeds: Vec<u64>,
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
    /// Named detector settings; `--detector` overrides single fields of it.
    #[arg(long, value_enum, default_value_t = DetectorProfile::Default)]
    pub detector_profile: DetectorProfile,
    /// Detector settings as JSON (fields of DetectorConfig; missing ones keep the profile's).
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
    /// Save the service's final map (map.png), draw the top-down SVG, and write the decision
    /// trace (`traces/<policy>_<id>.jsonl`), of every episode whose id starts with this prefix.
    #[arg(long)]
    pub save_maps: Option<String>,
    /// Play only the episodes whose id starts with this prefix (e.g. `house_3-07`), each
    /// drawn exactly as in the full run, so one episode of a run can be replayed on its own.
    #[arg(long)]
    pub episode_prefix: Option<String>,
    /// Write the houses used to this scene file.
    #[arg(long)]
    pub export_scenes: Option<PathBuf>,
    /// Who answers the scene-graph policies' questions: `embedded` or `llm`.
    #[arg(long, default_value = "embedded")]
    pub reasoner: String,
    /// With `--reasoner llm`: every frame waits for all its LLM answers (reproducible).
    #[arg(long)]
    pub sync_llm: bool,
    /// Run every episode on its own in-process server, so that no session shares the LLM
    /// pool's caches with an earlier one (ignored with --server).
    #[arg(long)]
    pub server_per_episode: bool,
    /// The in-process server's LLM endpoint (ignored with --server).
    #[command(flatten)]
    pub llm: LlmEndpointArgs,
    #[arg(long)]
    pub quiet: bool,
    /// Run nothing: rebuild `--out`'s multi-seed report from its `seed_N/results.json`.
    #[arg(long)]
    pub summarize_only: bool,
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
    pub success_rule: String,
    pub detector_profile: DetectorProfile,
    pub detector: DetectorConfig,
    pub depth_noise_sigma_m_per_m: f32,
    #[serde(default = "default_reasoner")]
    pub reasoner: String,
    #[serde(default)]
    pub sync_llm: bool,
    /// `--episode-prefix`: only these episodes were played.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub episode_prefix: Option<String>,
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
        if p != ORACLE && !POLICIES.contains(&p.as_str()) {
            anyhow::bail!(
                "--policies: unknown policy {p:?}; expected one of: {}, {ORACLE}",
                POLICIES.join(", ")
            );
        }
    }
    Ok(())
}

fn load_houses(args: &SimArgs, seed: u64, count: usize) -> anyhow::Result<(Vec<House>, String)> {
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
    let cfg = ComposeConfig::default();
    let (file, kind) = match args.suite {
        Suite::Large => (
            compose_hallway_scene_file(&loaded.rooms, seed, count, &cfg)?,
            "hallway houses",
        ),
        Suite::Smoke | Suite::Standard => (
            compose_scene_file(&loaded.rooms, seed, count, &cfg)?,
            "hub houses",
        ),
    };
    Ok((
        file.houses,
        format!("procthor rooms composed into {kind} from seed {seed}"),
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

/// What the simulator asks of an in-process service.
#[derive(Debug, Clone)]
pub struct LaunchOptions {
    pub max_sessions: usize,
    pub llm: LlmEndpointArgs,
}

/// A service someone started for the simulator: its base URL, and how to stop it.
pub struct RunningService {
    pub base_url: String,
    pub stop: tokio::sync::oneshot::Sender<()>,
    pub done: tokio::task::JoinHandle<anyhow::Result<()>>,
}

/// Starts the service in-process when no `--server` is given. The simulator cannot start
/// the service itself (it depends only on the wire contract); the `sgnav` binary passes one
/// that runs the real server on a free loopback port.
pub type Launcher = Arc<
    dyn Fn(LaunchOptions) -> Pin<Box<dyn Future<Output = anyhow::Result<RunningService>> + Send>>
        + Send
        + Sync,
>;

/// The service the episodes talk to: the given one, or one the launcher started.
struct Service {
    base: String,
    own: Option<RunningService>,
}

impl Service {
    async fn start(args: &SimArgs, launcher: Option<&Launcher>) -> anyhow::Result<Self> {
        if let Some(url) = &args.server {
            return Ok(Self {
                base: url.clone(),
                own: None,
            });
        }
        let Some(launch) = launcher else {
            anyhow::bail!("no --server given and no in-process service available");
        };
        let running = launch(LaunchOptions {
            max_sessions: args.concurrency * 2 + 16,
            llm: args.llm.clone(),
        })
        .await?;
        Ok(Self {
            base: running.base_url.clone(),
            own: Some(running),
        })
    }

    async fn stop(self) -> anyhow::Result<()> {
        if let Some(own) = self.own {
            let _ = own.stop.send(());
            own.done.await??;
        }
        Ok(())
    }
}

/// Houses and their episodes for one seed.
pub type Suites = Vec<(Arc<HouseEnv>, Vec<Episode>)>;

/// The houses and episodes `args` would run for `seed`, and where the scenes came from
/// (for benches that play the simulator's episodes their own way).
pub async fn prepare_suite(args: &SimArgs, seed: u64) -> anyhow::Result<(Suites, String)> {
    prepare(args, seed).await
}

async fn prepare(args: &SimArgs, seed: u64) -> anyhow::Result<(Suites, String)> {
    let (n_houses, per_house) = args.suite.size();
    let (houses, scene_source) = {
        let a = args.clone();
        tokio::task::spawn_blocking(move || load_houses(&a, seed, n_houses)).await??
    };
    if let Some(path) = &args.export_scenes {
        let path = if args.seeds.len() > 1 {
            path.with_extension(format!("seed{seed}.json"))
        } else {
            path.clone()
        };
        SceneFile {
            version: super::scene::SCENE_FORMAT_VERSION,
            houses: houses.clone(),
        }
        .save(&path)?;
    }
    let success_m = args.success_distance_m;
    // Goal regions cost a few Dijkstra solves per house: spread the houses over the cores.
    let threads = std::thread::available_parallelism().map_or(2, |n| n.get());
    let chunk = houses.len().div_ceil(threads).max(1);
    let mut handles = Vec::new();
    for (c, part) in houses.chunks(chunk).enumerate() {
        let part: Vec<House> = part.to_vec();
        handles.push(tokio::task::spawn_blocking(move || {
            part.into_iter()
                .enumerate()
                .map(|(k, h)| {
                    let i = c * chunk + k;
                    let env = HouseEnv::new(h, success_m)?;
                    let eps = env.sample_episodes(per_house, seed.wrapping_add(7919 * i as u64));
                    Ok((Arc::new(env), eps))
                })
                .collect::<Result<Vec<_>, super::scene::SceneError>>()
        }));
    }
    let mut envs = Vec::new();
    for h in handles {
        envs.extend(h.await??);
    }
    Ok((envs, scene_source))
}

pub async fn run(args: SimArgs, launcher: Option<Launcher>) -> anyhow::Result<()> {
    if args.summarize_only {
        println!("{}", super::seed_report::resummarize(&args.out)?);
        return Ok(());
    }
    check_policies(&args.policies)?;
    if args.concurrency == 0 {
        anyhow::bail!("--concurrency must be at least 1");
    }
    let detector = args
        .detector_profile
        .config_with(args.detector.as_deref())
        .map_err(|e| anyhow::anyhow!("--detector: {e}"))?;
    detector.validate()?;
    let seeds = if args.seeds.is_empty() {
        vec![args.seed]
    } else {
        args.seeds.clone()
    };
    let started = Instant::now();
    let service = if args.server_per_episode && args.server.is_none() {
        None
    } else {
        Some(Service::start(&args, launcher.as_ref()).await?)
    };
    let mut per_seed: Vec<(u64, Vec<Aggregate>)> = Vec::new();
    let mut last_summary = String::new();
    for &seed in &seeds {
        let seed_started = Instant::now();
        let (mut envs, scene_source) = prepare(&args, seed).await?;
        if let Some(prefix) = &args.episode_prefix {
            for (_, eps) in &mut envs {
                eps.retain(|e| e.id.starts_with(prefix.as_str()));
            }
            envs.retain(|(_, eps)| !eps.is_empty());
            if envs.is_empty() {
                anyhow::bail!(
                    "--episode-prefix {prefix:?}: no episode of seed {seed} has such an id"
                );
            }
        }
        let out = if seeds.len() > 1 {
            args.out.join(format!("seed_{seed}"))
        } else {
            args.out.clone()
        };
        let config = RunConfig {
            suite: args.suite,
            policies: args.policies.clone(),
            transport: args.transport,
            seed,
            width: args.width,
            height: args.height,
            hfov_deg: args.hfov_deg,
            max_steps: args.max_steps,
            success_distance_m: args.success_distance_m,
            scene_source,
            houses: envs.iter().map(|(e, _)| e.house.id.clone()).collect(),
            episodes_per_house: args.suite.size().1,
            success_rule: SUCCESS_RULE.to_string(),
            detector_profile: args.detector_profile,
            detector: detector.clone(),
            depth_noise_sigma_m_per_m: args.depth_noise,
            reasoner: args.reasoner.clone(),
            sync_llm: args.sync_llm,
            episode_prefix: args.episode_prefix.clone(),
        };
        if !args.quiet {
            eprintln!(
                "sgnav sim: seed {seed}, {} houses, {} episodes, policies {:?}, {}x{} camera, detector profile {}",
                envs.len(),
                envs.iter().map(|(_, e)| e.len()).sum::<usize>(),
                args.policies,
                args.width,
                args.height,
                args.detector_profile.as_str(),
            );
        }
        if args.graph_eval {
            let base = match &service {
                Some(s) => s.base.clone(),
                None => anyhow::bail!("--graph-eval needs one server; drop --server-per-episode"),
            };
            let client = NavClient::connect(args.transport, &base).await?;
            // Goal hallucinations would end the exploration early and are not what is measured.
            let no_false_goals = DetectorConfig {
                false_positive_rate: 0.0,
                lookalike_episode_prob: 0.0,
                burst_rate: 0.0,
                ..detector.clone()
            };
            let sim = Arc::new(sim_settings(&args, &no_false_goals, &out));
            let report = super::graph_eval::run(&client, &envs, &sim).await?;
            std::fs::create_dir_all(&out)?;
            std::fs::write(
                out.join("graph_eval.json"),
                serde_json::to_string_pretty(&report)?,
            )?;
            println!("{}", super::graph_eval::markdown(&report));
            continue;
        }
        let results = run_jobs(&args, &service, launcher.as_ref(), &envs, &detector, &out).await?;
        let wall_s = seed_started.elapsed().as_secs_f64();
        last_summary = report::write_all(
            &out,
            &config,
            &results,
            &envs,
            wall_s,
            args.save_maps.as_deref(),
        )?;
        per_seed.push((seed, report::aggregates(&config, &results)));
    }
    if let Some(s) = service {
        s.stop().await?;
    }
    if args.graph_eval {
        return Ok(());
    }
    let summary = if seeds.len() > 1 {
        let run = super::seed_report::SeedRun {
            suite: args.suite,
            policies: args.policies.clone(),
            detector_profile: args.detector_profile.as_str().to_string(),
            detector: detector.clone(),
            width: args.width,
            height: args.height,
        };
        let wall_s = started.elapsed().as_secs_f64();
        super::seed_report::write_seed_summary(&args.out, &run, &per_seed, Some(wall_s))?
    } else {
        last_summary
    };
    if !args.quiet {
        println!("{summary}");
        println!("wrote {}", args.out.display());
    }
    Ok(())
}

/// Every policy on every episode of one seed, `--concurrency` at a time.
async fn run_jobs(
    args: &SimArgs,
    service: &Option<Service>,
    launcher: Option<&Launcher>,
    envs: &Suites,
    detector: &DetectorConfig,
    out: &std::path::Path,
) -> anyhow::Result<Vec<EpisodeResult>> {
    let client = match service {
        Some(s) => Some(NavClient::connect(args.transport, &s.base).await?),
        None => None,
    };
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
    let sim = Arc::new(sim_settings(args, detector, out));
    let mut tasks = Vec::new();
    for (policy, env, ep) in jobs {
        let permits = permits.clone();
        let client = client.clone();
        let progress = progress.clone();
        let sim = sim.clone();
        let args = args.clone();
        let launcher = launcher.cloned();
        tasks.push(tokio::spawn(async move {
            let _permit = permits.acquire_owned().await;
            let r = if policy == ORACLE {
                let (env, ep, sim) = (env.clone(), ep.clone(), sim.clone());
                tokio::task::spawn_blocking(move || run_oracle(&env, &ep, &sim))
                    .await
                    .map_err(anyhow::Error::from)
            } else if let Some(client) = &client {
                run_episode(client, env, ep, &policy, &sim).await
            } else {
                // A fresh server for this episode alone: nothing cached by earlier sessions.
                let own = Service::start(&args, launcher.as_ref()).await?;
                let client = NavClient::connect(args.transport, &own.base).await?;
                let r = run_episode(&client, env, ep, &policy, &sim).await;
                own.stop().await?;
                r
            };
            progress.tick();
            r
        }));
    }
    let mut results = Vec::new();
    for t in tasks {
        results.push(t.await??);
    }
    Ok(results)
}

fn sim_settings(
    args: &SimArgs,
    detector: &DetectorConfig,
    out: &std::path::Path,
) -> EpisodeSettings {
    EpisodeSettings {
        reasoner: args.reasoner.clone(),
        sync_llm: args.sync_llm,
        save_maps: args.save_maps.clone(),
        out: Some(out.to_path_buf()),
        width: args.width,
        height: args.height,
        hfov_deg: args.hfov_deg,
        max_steps: args.max_steps,
        success_m: args.success_distance_m,
        detector: detector.clone(),
        depth_noise: args.depth_noise,
        frame_period: None,
    }
}

/// Settings for the benches that play episodes outside a suite run (`sgnav bench
/// --gpu-host`, `--episode-speed`): camera, detector, reasoner and step budget from `args`,
/// nothing saved, and frames on `frame_period`.
pub fn bench_settings(
    args: &SimArgs,
    frame_period: Option<std::time::Duration>,
) -> anyhow::Result<EpisodeSettings> {
    let detector = args
        .detector_profile
        .config_with(args.detector.as_deref())
        .map_err(|e| anyhow::anyhow!("detector: {e}"))?;
    let mut settings = sim_settings(args, &detector, std::path::Path::new(""));
    settings.out = None;
    settings.save_maps = None;
    settings.frame_period = frame_period;
    Ok(settings)
}

#[cfg(test)]
mod tests {
    use super::*;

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
