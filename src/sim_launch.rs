//! `sgnav sim` without `--server`: the real service, started in-process on a free loopback
//! port for the simulator (which cannot start it itself, since it depends only on the wire
//! contract).

use sgnav_sim::runner::{LaunchOptions, Launcher, LlmEndpointArgs, RunningService};
use std::sync::Arc;

/// An endpoint from the command line's `--llm-*` flags (`sgnav sim`, `sgnav bench`).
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

fn endpoints(llm: &LlmEndpointArgs) -> anyhow::Result<Vec<crate::llm::EndpointConfig>> {
    match &llm.llm_url {
        Some(url) => Ok(vec![llm_endpoint(url, &llm.llm_model, &llm.llm_dialect)?]),
        None => Ok(Vec::new()),
    }
}

async fn start(opts: LaunchOptions) -> anyhow::Result<RunningService> {
    let mut cfg = crate::config::Config::default();
    cfg.server.listen = "127.0.0.1:0".to_string();
    cfg.session.max_sessions = opts.max_sessions;
    // The evaluation measures navigation, not durability: its sessions are not stored.
    cfg.storage.url = "none".to_string();
    cfg.llm.endpoints = endpoints(&opts.llm)?;
    let cfg = Arc::new(cfg);
    let (listener, addr) = crate::api::bind(&cfg).await?;
    let (stop, rx) = tokio::sync::oneshot::channel::<()>();
    let done = tokio::spawn(crate::api::serve(cfg, listener, async move {
        let _ = rx.await;
    }));
    Ok(RunningService {
        base_url: format!("http://{addr}"),
        stop,
        done,
    })
}

/// The launcher `sgnav_sim::runner::run` takes.
pub fn launcher() -> Launcher {
    Arc::new(|opts| Box::pin(start(opts)))
}
