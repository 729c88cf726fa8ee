//! `sgnav serve | sim | bench | keys | replay`: the service, the simulated robot, the
//! benchmark that prints its numbers, API-key generation, and the offline replay of a
//! recorded session.

use clap::{Parser, Subcommand};
use sgnav::config::Config;
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::Arc;

#[derive(Parser)]
#[command(
    name = "sgnav",
    version,
    about = "Navigation brain for robot fleets (SG-Nav as a service)"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run the HTTP + gRPC service on one port.
    Serve {
        /// TOML configuration file (defaults, then this file, then SGNAV__SECTION__KEY).
        #[arg(long, env = "SGNAV_CONFIG")]
        config: Option<PathBuf>,
        /// Overrides server.listen, e.g. 0.0.0.0:8080.
        #[arg(long)]
        listen: Option<String>,
        /// Serve without API keys on a non-loopback address (sets auth.insecure): every
        /// caller is then an admin.
        #[arg(long)]
        insecure: bool,
    },
    /// API keys: `sgnav keys new --role robot --name r2`.
    Keys {
        #[command(subcommand)]
        command: KeysCommand,
    },
    /// Play the robot: ObjectNav episodes in simulated houses through the public API.
    Sim(Box<sgnav_sim::runner::SimArgs>),
    /// Measure per-frame stage times and throughput under load (`sgnav-bench` adds the
    /// session heap).
    Bench(Box<sgnav::bench::BenchArgs>),
    /// Run a recorded session again offline (a bag from `GET /v1/sessions/{id}/export`, or
    /// `--session ID` from the store; LLM sessions from their reasoner tapes) and report
    /// the first decision that differs. Exit status 0: identical; 1: a decision differs; 2:
    /// it could not be replayed.
    Replay(sgnav::replay::ReplayArgs),
}

#[derive(Subcommand)]
enum KeysCommand {
    /// Prints a new random key once, with the configuration lines that hold its hash.
    New {
        /// robot, viewer or admin.
        #[arg(long)]
        role: String,
        /// The key's name: shown in logs and recorded as the owner of its sessions.
        #[arg(long)]
        name: String,
    },
}

fn load_config(
    path: Option<&std::path::Path>,
    listen: Option<String>,
    insecure: bool,
) -> Result<Config, String> {
    // Validation runs after the flags are applied: `--insecure` and `--listen` decide
    // whether serving without keys is allowed.
    let mut cfg = Config::load_unvalidated(path).map_err(|e| e.to_string())?;
    if let Some(l) = listen {
        cfg.server.listen = l;
    }
    if insecure {
        cfg.auth.insecure = true;
    }
    cfg.validate().map_err(|e| e.to_string())?;
    Ok(cfg)
}

/// `sgnav keys new`: the key on one line (shown only now), then the TOML to configure.
fn new_key(role: &str, name: &str) -> anyhow::Result<()> {
    let role = sgnav::auth::Role::parse(role)
        .ok_or_else(|| anyhow::anyhow!("--role must be robot, viewer or admin, got {role:?}"))?;
    let probe = sgnav::auth::AuthConfig {
        keys: vec![sgnav::auth::KeyConfig {
            name: name.to_string(),
            role,
            hash: sgnav::auth::KeyHash::of("probe").to_config(),
            quota: None,
        }],
        ..Default::default()
    };
    if let Some(problem) = probe.problems("127.0.0.1:0").into_iter().next() {
        anyhow::bail!("{problem}");
    }
    let key = sgnav::auth::new_key()?;
    let hash = sgnav::auth::KeyHash::of(&key).to_config();
    println!("key (shown once; give it to the client as `Authorization: Bearer <key>`):");
    println!("{key}");
    println!();
    println!("configuration (sgnav.toml, or a keys_file under [[keys]]):");
    println!("[[auth.keys]]");
    println!("name = \"{name}\"");
    println!("role = \"{}\"", role.as_str());
    println!("hash = \"{hash}\"");
    Ok(())
}

/// `sgnav replay`'s exit status: 0 identical, 1 a decision differs, 2 the session could
/// not be replayed.
async fn replay(args: sgnav::replay::ReplayArgs) -> ExitCode {
    match sgnav::replay::run(args).await {
        Ok(true) => ExitCode::SUCCESS,
        Ok(false) => ExitCode::from(1),
        Err(e) => {
            eprintln!("sgnav replay: {e}");
            ExitCode::from(2)
        }
    }
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let runtime = match tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()
    {
        Ok(rt) => rt,
        Err(e) => {
            eprintln!("sgnav: cannot start the async runtime: {e}");
            return ExitCode::FAILURE;
        }
    };
    let result: anyhow::Result<ExitCode> = runtime.block_on(async move {
        match cli.command {
            Command::Serve {
                config,
                listen,
                insecure,
            } => {
                let cfg =
                    load_config(config.as_deref(), listen, insecure).map_err(anyhow::Error::msg)?;
                sgnav::telemetry::init(&cfg.log);
                let (listener, addr) = sgnav::api::bind(&cfg).await?;
                tracing::info!(%addr, "sgnav listening (HTTP and gRPC)");
                sgnav::api::serve(Arc::new(cfg), listener, sgnav::api::shutdown_signal())
                    .await
                    .map(|()| ExitCode::SUCCESS)
            }
            Command::Keys {
                command: KeysCommand::New { role, name },
            } => new_key(&role, &name).map(|()| ExitCode::SUCCESS),
            Command::Bench(args) => sgnav::bench::run(*args, None)
                .await
                .map(|()| ExitCode::SUCCESS),
            Command::Sim(args) => {
                sgnav_sim::runner::run(*args, Some(sgnav::sim_launch::launcher()))
                    .await
                    .map(|()| ExitCode::SUCCESS)
            }
            Command::Replay(args) => Ok(replay(args).await),
        }
    });
    match result {
        Ok(code) => code,
        Err(e) => {
            eprintln!("sgnav: {e:#}");
            ExitCode::FAILURE
        }
    }
}
