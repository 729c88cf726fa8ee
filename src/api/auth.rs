//! Authentication on the one port: a layer that turns `Authorization: Bearer <key>` (or,
//! for an event stream only, `?ticket=`) into a [`Principal`] in the request's
//! extensions, and answers 401 problem+json (HTTP) or UNAUTHENTICATED (gRPC) when there
//! is none. What a principal may do is decided per handler with [`authorize_session`]
//! and [`Principal::check`], so the owner of a session can be looked up first.

use super::error::ApiError;
use crate::auth::{Access, Auth, MetricsAccess, Principal, Role};
use crate::metrics::{Metrics, RejectLabels};
use crate::session::Registry;
use axum::extract::{Request, State};
use axum::http::{HeaderMap, Method, header};
use axum::middleware::Next;
use axum::response::{IntoResponse, Response};
use std::sync::Arc;

/// What the authentication layer holds.
#[derive(Clone)]
pub struct AuthState {
    pub auth: Arc<Auth>,
    pub metrics: Arc<Metrics>,
}

/// Paths anyone may call: probes, the dashboard's static files (they hold no data),
/// gRPC health and reflection, and `/metrics` when `auth.metrics = "open"`.
fn is_open(path: &str, metrics: MetricsAccess) -> bool {
    matches!(path, "/healthz" | "/readyz" | "/")
        || path.starts_with("/assets/")
        || path.starts_with("/grpc.health.v1.Health/")
        || path.starts_with("/grpc.reflection.")
        || (path == "/metrics" && metrics == MetricsAccess::Open)
}

fn is_grpc(headers: &HeaderMap) -> bool {
    headers
        .get(header::CONTENT_TYPE)
        .and_then(|v| v.to_str().ok())
        .is_some_and(|v| v.starts_with("application/grpc"))
}

/// The bearer token, `Err` for an `Authorization` header that is not one.
fn bearer(headers: &HeaderMap) -> Option<Result<&str, ()>> {
    let value = headers.get(header::AUTHORIZATION)?;
    let token = value
        .to_str()
        .ok()
        .and_then(|v| {
            let (scheme, rest) = v.split_once(' ')?;
            scheme.eq_ignore_ascii_case("bearer").then(|| rest.trim())
        })
        .filter(|t| !t.is_empty());
    Some(token.ok_or(()))
}

/// For `GET /v1/sessions/{id}/events?ticket=T`: the session id and the ticket.
fn event_ticket<'a>(
    method: &Method,
    path: &'a str,
    query: Option<&'a str>,
) -> Option<(&'a str, &'a str)> {
    if method != Method::GET {
        return None;
    }
    let id = path
        .strip_prefix("/v1/sessions/")?
        .strip_suffix("/events")?;
    if id.is_empty() || id.contains('/') {
        return None;
    }
    let ticket = query?
        .split('&')
        .find_map(|kv| kv.strip_prefix("ticket="))?;
    Some((id, ticket))
}

/// The authentication layer. With no keys configured every request is served as
/// [`Principal::unauthenticated`] (an admin).
pub async fn authenticate(State(st): State<AuthState>, mut req: Request, next: Next) -> Response {
    if !st.auth.enabled() {
        req.extensions_mut().insert(Principal::unauthenticated());
        return next.run(req).await;
    }
    let path = req.uri().path();
    if is_open(path, st.auth.metrics) {
        return next.run(req).await;
    }
    let grpc = is_grpc(req.headers());
    let principal = match bearer(req.headers()) {
        Some(Ok(key)) => st
            .auth
            .keys
            .authenticate(key)
            .ok_or("the API key is not valid"),
        Some(Err(())) => Err("the Authorization header must be `Bearer <API key>`"),
        None => match event_ticket(req.method(), path, req.uri().query()) {
            Some((id, ticket)) => st
                .auth
                .tickets
                .redeem(ticket, id, crate::session::unix_now_s())
                .ok_or("the event-stream ticket is not valid for this session, or has expired"),
            None => Err("this route needs an API key: send `Authorization: Bearer <API key>`"),
        },
    };
    match principal {
        Ok(p) => {
            req.extensions_mut().insert(p);
            next.run(req).await
        }
        Err(why) => {
            let e = ApiError::Unauthenticated(why.to_string());
            st.metrics
                .rejected
                .get_or_create(&RejectLabels {
                    problem: e.slug(),
                    transport: if grpc { "grpc" } else { "http" },
                })
                .inc();
            if grpc {
                e.to_status()
                    .into_http::<axum::body::Body>()
                    .into_response()
            } else {
                e.into_response()
            }
        }
    }
}

/// The limits of `who`'s key for a session it creates.
pub fn creator(who: &Principal) -> crate::session::Creator<'_> {
    crate::session::Creator {
        owner: who.owner(),
        max_sessions: who.max_sessions(),
        llm_question_budget: who.llm_question_budget(),
    }
}

/// Checks `who` may send a frame to session `id`, then takes the frame from its key's
/// rate (429 `quota-exceeded` with the wait when over it).
pub async fn authorize_frame(
    registry: &Arc<Registry>,
    who: &Principal,
    id: &str,
) -> Result<(), ApiError> {
    authorize_session(registry, who, Access::WriteSession, id).await?;
    who.take_frame()
        .map_err(|wait_s| ApiError::frame_rate(who, wait_s))
}

/// Restores session `id` if the store has it open, checks that `who` may do `access` on
/// it (robots only on the sessions they created), and then, for a read, reads it back
/// into the history if the store has it closed. An unknown id is 404 (after the role
/// check for viewers and admins, after the owner lookup for robots).
pub async fn authorize_session(
    registry: &Arc<Registry>,
    who: &Principal,
    access: Access,
    id: &str,
) -> Result<(), ApiError> {
    let retry_after_s = registry.config().session.retry_after_s;
    let reject = |e| ApiError::from_session(e, retry_after_s);
    registry.load(id).await.map_err(reject)?;
    if who.role == Role::Robot {
        let owner = registry.owner_of(id).await.map_err(reject)?;
        who.check(access, owner.as_deref())?;
    } else {
        who.check(access, None)?;
    }
    // Only once allowed: reading a closed session back costs a replay of its frames.
    if access == Access::ReadSession {
        registry.load_closed(id).await.map_err(reject)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bearer_tokens_are_parsed_strictly() {
        let mut h = HeaderMap::new();
        assert!(bearer(&h).is_none());
        h.insert(header::AUTHORIZATION, "Bearer sgk_x".parse().unwrap());
        assert_eq!(bearer(&h), Some(Ok("sgk_x")));
        h.insert(header::AUTHORIZATION, "bearer  sgk_y ".parse().unwrap());
        assert_eq!(bearer(&h), Some(Ok("sgk_y")));
        for bad in ["Basic abc", "Bearer", "Bearer ", "sgk_x"] {
            h.insert(header::AUTHORIZATION, bad.parse().unwrap());
            assert_eq!(bearer(&h), Some(Err(())), "{bad}");
        }
    }

    #[test]
    fn tickets_are_taken_only_for_an_event_stream() {
        let get = Method::GET;
        assert_eq!(
            event_ticket(&get, "/v1/sessions/abc/events", Some("x=1&ticket=T")),
            Some(("abc", "T"))
        );
        assert_eq!(
            event_ticket(&get, "/v1/sessions/abc/graph", Some("ticket=T")),
            None
        );
        assert_eq!(
            event_ticket(&Method::POST, "/v1/sessions/abc/events", Some("ticket=T")),
            None
        );
        assert_eq!(
            event_ticket(&get, "/v1/sessions/a/b/events", Some("ticket=T")),
            None
        );
        assert_eq!(event_ticket(&get, "/v1/sessions/abc/events", None), None);
    }

    #[test]
    fn open_paths() {
        for p in [
            "/healthz",
            "/readyz",
            "/",
            "/assets/app.js",
            "/grpc.health.v1.Health/Check",
        ] {
            assert!(is_open(p, MetricsAccess::Key), "{p}");
        }
        assert!(!is_open("/metrics", MetricsAccess::Key));
        assert!(is_open("/metrics", MetricsAccess::Open));
        for p in [
            "/v1/sessions",
            "/v1/llm",
            "/sgnav.v1.Navigator/ListSessions",
        ] {
            assert!(!is_open(p, MetricsAccess::Open), "{p}");
        }
    }
}
