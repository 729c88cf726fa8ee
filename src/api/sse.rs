//! `GET /v1/sessions/{id}/events`: decisions and graph versions as server-sent events.
//! The stream ends when the session closes or the server shuts down, so a drain never
//! waits on an idle dashboard.

use super::error::ApiError;
use super::http::AppState;
use crate::auth::{Access, Principal};
use crate::session::SessionEvent;
use axum::extract::{Extension, Path, State};
use axum::response::sse::{Event, KeepAlive, Sse};
use axum::response::{IntoResponse, Response};
use std::convert::Infallible;
use tokio::sync::broadcast::error::RecvError;

fn json_event(name: &str, value: &impl serde::Serialize) -> Option<Event> {
    Event::default().event(name).json_data(value).ok()
}

/// `POST /v1/sessions/{id}/events/ticket`: a short-lived ticket that opens this
/// session's event stream as `?ticket=`, for clients that cannot set headers (a browser's
/// `EventSource`); see [`crate::auth::Tickets`].
pub async fn events_ticket(
    State(st): State<AppState>,
    Extension(who): Extension<Principal>,
    Path(id): Path<String>,
) -> Result<Response, ApiError> {
    st.authorize(&who, Access::ReadSession, &id).await?;
    st.registry
        .get(&id)
        .map_err(|e| ApiError::from_session(e, st.registry.config().session.retry_after_s))?;
    let (ticket, expires_at_s) = st
        .auth
        .tickets
        .issue(&who, &id, crate::session::unix_now_s())
        .ok_or_else(|| ApiError::internal("cannot sign an event-stream ticket"))?;
    Ok(axum::Json(serde_json::json!({
        "ticket": ticket,
        "expires_at_s": expires_at_s,
    }))
    .into_response())
}

pub async fn session_events(
    State(st): State<AppState>,
    Extension(who): Extension<Principal>,
    Path(id): Path<String>,
) -> Result<Response, ApiError> {
    st.authorize(&who, Access::ReadSession, &id).await?;
    let handle = st
        .registry
        .get(&id)
        .map_err(|e| ApiError::from_session(e, st.registry.config().session.retry_after_s))?;
    let mut rx = handle.subscribe();
    let shutdown = st.registry.streams_token();
    let first = json_event("session", &handle.info());
    let stream = async_stream::stream! {
        if let Some(ev) = first {
            yield Ok::<Event, Infallible>(ev);
        }
        loop {
            let next = tokio::select! {
                _ = shutdown.cancelled() => break,
                next = rx.recv() => next,
            };
            match next {
                Ok(SessionEvent::Decision(d)) => {
                    if let Some(ev) = json_event("decision", d.as_ref()) {
                        yield Ok(ev);
                    }
                }
                Ok(SessionEvent::Graph { version, nodes, edges }) => {
                    let body = serde_json::json!({"version": version, "nodes": nodes, "edges": edges});
                    if let Some(ev) = json_event("graph", &body) {
                        yield Ok(ev);
                    }
                }
                Ok(SessionEvent::Closed { reason }) => {
                    if let Some(ev) = json_event("closed", &serde_json::json!({"reason": reason})) {
                        yield Ok(ev);
                    }
                    break;
                }
                Err(RecvError::Lagged(n)) => {
                    if let Some(ev) = json_event("lagged", &serde_json::json!({"missed": n})) {
                        yield Ok(ev);
                    }
                }
                Err(RecvError::Closed) => break,
            }
        }
    };
    Ok(Sse::new(stream)
        .keep_alive(KeepAlive::default())
        .into_response())
}
