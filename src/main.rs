//! `sgnav serve | bench`: the service, and the benchmark that prints its numbers.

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
    },
    /// Play the robot: ObjectNav episodes in simulated houses through the public API.
    Sim(Box<sgnav_sim::runner::SimArgs>),
    /// Measure per-frame stage times and throughput under load (`sgnav-bench` adds the
    /// session heap).
    Bench(sgnav::bench::BenchArgs),
}

fn load_config(path: Option<&std::path::Path>, listen: Option<String>) -> Result<Config, String> {
    let mut cfg = Config::load(path).map_err(|e| e.to_string())?;
    if let Some(l) = listen {
        cfg.server.listen = l;
        cfg.validate().map_err(|e| e.to_string())?;
    }
    Ok(cfg)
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
    let result: anyhow::Result<()> = runtime.block_on(async move {
        match cli.command {
            Command::Serve { config, listen } => {
                let cfg = load_config(config.as_deref(), listen).map_err(anyhow::Error::msg)?;
                sgnav::telemetry::init(&cfg.log);
                let (listener, addr) = sgnav::api::bind(&cfg).await?;
                tracing::info!(%addr, "sgnav listening (HTTP and gRPC)");
                sgnav::api::serve(Arc::new(cfg), listener, sgnav::api::shutdown_signal()).await
            }
            Command::Bench(args) => sgnav::bench::run(args, None).await,
            Command::Sim(args) => {
                sgnav_sim::runner::run(*args, Some(sgnav::sim_launch::launcher())).await
            }
        }
    });
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("sgnav: {e:#}");
            ExitCode::FAILURE
        }
    }
}
