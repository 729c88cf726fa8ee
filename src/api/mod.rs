//! HTTP (axum) and gRPC (tonic) on one port. Handlers are stateless; they route to the
//! session registry.

// Input flows through here: index only with checks.
#![deny(clippy::indexing_slicing)]

pub mod auth;
mod dashboard;
pub mod dto;
pub mod error;
mod grpc;
pub(crate) mod grpc_convert;
pub mod http;
pub mod json;
mod sse;
pub mod tls;

/// The gRPC contract `sgnav.v1`, generated in `sgnav-client`.
pub use sgnav_client::pb;

use crate::config::Config;
use crate::metrics::{Metrics, RejectLabels};
use crate::session::Registry;
use axum::Router;
use axum::extract::{DefaultBodyLimit, Request, State};
use axum::middleware::Next;
use axum::response::Response;
use axum::serve::ListenerExt;
use error::RejectedSlug;
use futures::future::Either;
use pb::navigator_server::NavigatorServer;
use std::future::Future;
use std::net::SocketAddr;
use std::sync::Arc;
use std::time::Duration;
use tokio::net::TcpListener;
use tokio_util::sync::CancellationToken;

/// Counts every problem response by type, whichever handler produced it.
async fn count_rejections(
    State(metrics): State<Arc<Metrics>>,
    req: Request,
    next: Next,
) -> Response {
    let resp = next.run(req).await;
    if let Some(RejectedSlug(slug)) = resp.extensions().get::<RejectedSlug>() {
        metrics
            .rejected
            .get_or_create(&RejectLabels {
                problem: slug,
                transport: "http",
            })
            .inc();
    }
    resp
}

/// What `build_app` hands back besides the router: the gRPC health reporter, so the
/// caller can flip it to NOT_SERVING while draining.
pub struct App {
    pub router: Router,
    pub health: tonic_health::server::HealthReporter,
}

pub async fn build_app(registry: Arc<Registry>) -> anyhow::Result<App> {
    let limit = registry.config().server.max_body_bytes;
    json::set_body_limit_hint(limit);
    let metrics = registry.metrics().clone();
    let auth = Arc::new(crate::auth::Auth::from_config(&registry.config().auth)?);
    if auth.enabled() {
        tracing::info!(
            keys = auth.keys.len(),
            "authentication on: requests need an API key"
        );
    } else {
        tracing::warn!("authentication off (no auth.keys): every caller is an admin");
    }
    let auth_state = auth::AuthState {
        auth: auth.clone(),
        metrics: metrics.clone(),
    };
    let http = http::router(http::AppState {
        registry: registry.clone(),
        auth,
    })
    .layer(axum::middleware::from_fn_with_state(
        metrics,
        count_rejections,
    ))
    .layer(DefaultBodyLimit::max(limit));

    let navigator = NavigatorServer::new(grpc::NavigatorService {
        registry: registry.clone(),
    })
    .max_decoding_message_size(limit)
    .max_encoding_message_size(limit);
    let (health, health_service) = tonic_health::server::health_reporter();
    health
        .set_serving::<NavigatorServer<grpc::NavigatorService>>()
        .await;
    let reflection = tonic_reflection::server::Builder::configure()
        .register_encoded_file_descriptor_set(pb::FILE_DESCRIPTOR_SET)
        .register_encoded_file_descriptor_set(tonic_health::pb::FILE_DESCRIPTOR_SET)
        .build_v1()?;
    let reflection_alpha = tonic_reflection::server::Builder::configure()
        .register_encoded_file_descriptor_set(pb::FILE_DESCRIPTOR_SET)
        .register_encoded_file_descriptor_set(tonic_health::pb::FILE_DESCRIPTOR_SET)
        .build_v1alpha()?;
    let router = Router::new()
        .route_service("/sgnav.v1.Navigator/{*method}", navigator)
        .route_service("/grpc.health.v1.Health/{*method}", health_service)
        .route_service("/grpc.reflection.v1.ServerReflection/{*method}", reflection)
        .route_service(
            "/grpc.reflection.v1alpha.ServerReflection/{*method}",
            reflection_alpha,
        )
        .merge(http)
        .layer(axum::middleware::from_fn_with_state(
            auth_state,
            auth::authenticate,
        ));
    Ok(App { router, health })
}

/// Binds `server.listen` (port 0 picks a free port).
pub async fn bind(cfg: &Config) -> anyhow::Result<(TcpListener, SocketAddr)> {
    let listener = TcpListener::bind(&cfg.server.listen).await?;
    let addr = listener.local_addr()?;
    Ok((listener, addr))
}

/// Serves until `shutdown` resolves, then drains: new frames get 503, streams end,
/// in-flight requests finish (up to `server.shutdown_grace_s`), and actors stop. With
/// `server.tls` set, connections are TLS-terminated first (see [`tls::TlsListener`]).
pub async fn serve(
    cfg: Arc<Config>,
    listener: TcpListener,
    shutdown: impl Future<Output = ()> + Send + 'static,
) -> anyhow::Result<()> {
    let tls = cfg.server.tls.server_config()?;
    cfg.server.tls.log_mode();
    let metrics = Arc::new(Metrics::new());
    let storage = crate::storage::Storage::open(&cfg.storage, metrics.storage.clone()).await?;
    if storage.is_none() {
        tracing::warn!(
            "storage.url = \"none\": sessions live in memory only and are lost on restart"
        );
    }
    let sweeper = CancellationToken::new();
    if let Some(storage) = storage.clone() {
        tokio::spawn(sweep_closed_sessions(storage, sweeper.clone()));
    }
    let registry = Registry::new(cfg.clone(), metrics, storage)?;
    let App { router, health } = build_app(registry.clone()).await?;
    dashboard::log_libraries();
    let signalled = CancellationToken::new();
    let drain = {
        let registry = registry.clone();
        let signalled = signalled.clone();
        let health = health.clone();
        async move {
            shutdown.await;
            tracing::info!("shutdown requested; draining");
            registry.begin_drain();
            health
                .set_not_serving::<NavigatorServer<grpc::NavigatorService>>()
                .await;
            signalled.cancel();
        }
    };
    let grace = Duration::from_secs_f64(cfg.server.shutdown_grace_s);
    let server = match tls {
        None => Either::Left(
            axum::serve(listener.tap_io(|tcp| no_delay(tcp)), router)
                .with_graceful_shutdown(drain)
                .into_future(),
        ),
        Some(tls) => {
            let timeout = Duration::from_secs_f64(cfg.server.tls.handshake_timeout_s);
            let listener = tls::TlsListener::new(listener, tls, timeout)?;
            Either::Right(
                axum::serve(listener, router)
                    .with_graceful_shutdown(drain)
                    .into_future(),
            )
        }
    };
    tokio::pin!(server);
    tokio::select! {
        res = &mut server => res?,
        _ = async { signalled.cancelled().await; tokio::time::sleep(grace).await } => {
            tracing::warn!(grace_s = cfg.server.shutdown_grace_s, "grace period over; closing remaining connections");
        }
    }
    registry.close_all(grace).await;
    sweeper.cancel();
    tracing::info!("stopped");
    Ok(())
}

/// Turns Nagle's algorithm off on an accepted connection. Decisions are small writes
/// that follow a frame; an HTTP/2 answer is several (headers, data, trailers), and with
/// Nagle on each write after the first waits for the client's delayed ACK, which added
/// about 13 ms to every gRPC answer on loopback (`sgnav bench --sessions`).
pub(crate) fn no_delay(tcp: &tokio::net::TcpStream) {
    if let Err(e) = tcp.set_nodelay(true) {
        tracing::debug!(error = %e, "could not set TCP_NODELAY");
    }
}

/// Deletes closed sessions past `storage.retention_closed_s`, once a minute (the first
/// right away), until `stop`; a sweep is one short transaction, so stopping in the middle
/// of one loses nothing.
async fn sweep_closed_sessions(storage: crate::storage::Storage, stop: CancellationToken) {
    let mut every = tokio::time::interval(Duration::from_secs(60));
    every.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    loop {
        tokio::select! {
            _ = stop.cancelled() => return,
            _ = every.tick() => {}
        }
        if let Err(e) = storage.sweep(crate::session::unix_now_s()).await {
            tracing::warn!(error = %e, "sweeping closed sessions from the store failed");
        }
    }
}

/// Resolves on SIGTERM or ctrl-c.
pub async fn shutdown_signal() {
    let ctrl_c = async {
        if let Err(e) = tokio::signal::ctrl_c().await {
            tracing::error!(error = %e, "cannot listen for ctrl-c");
            std::future::pending::<()>().await;
        }
    };
    #[cfg(unix)]
    let term = async {
        match tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()) {
            Ok(mut s) => {
                s.recv().await;
            }
            Err(e) => {
                tracing::error!(error = %e, "cannot listen for SIGTERM");
                std::future::pending::<()>().await;
            }
        }
    };
    #[cfg(not(unix))]
    let term = std::future::pending::<()>();
    tokio::select! {
        _ = ctrl_c => {},
        _ = term => {},
    }
}
