//! HTTP routes. Handlers are stateless: they parse, route to the session registry, and
//! map the answer; all session state lives in the actors.

use super::auth::{authorize_frame, authorize_session, creator};
use super::dto::{FrameJson, Health, SessionList, raw_frame};
use super::error::ApiError;
use super::json::{ApiJson, read_body};
use super::sse;
use crate::auth::{Access, Auth, Principal};
use crate::session::history::{DEFAULT_PAGE, MAX_PAGE};
use crate::session::{CreateSessionRequest, Registry, SubmitError};
use axum::Router;
use axum::extract::rejection::QueryRejection;
use axum::extract::{Extension, Path, Query, State};
use axum::http::{HeaderMap, HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};
use std::collections::HashMap;
use std::sync::Arc;

#[derive(Clone)]
pub struct AppState {
    pub registry: Arc<Registry>,
    pub auth: Arc<Auth>,
}

impl AppState {
    fn retry_after_s(&self) -> u32 {
        self.registry.config().session.retry_after_s
    }

    /// Restores session `id` if needed and checks `who` may do `access` on it.
    pub(super) async fn authorize(
        &self,
        who: &Principal,
        access: Access,
        id: &str,
    ) -> Result<(), ApiError> {
        authorize_session(&self.registry, who, access, id).await
    }
}

/// Declares each route once: the router is built from this list and the OpenAPI drift
/// test compares the same list with `openapi.yaml`.
macro_rules! http_routes {
    ($( $method:ident $path:literal => $handler:path ),* $(,)?) => {
        /// Every HTTP route as `(METHOD, path)`, in OpenAPI path syntax.
        pub const ROUTES: &[(&str, &str)] = &[ $( (stringify!($method), $path) ),* ];

        fn build_routes() -> Router<AppState> {
            Router::new()
                $( .route($path, axum::routing::on(axum::routing::MethodFilter::$method, $handler)) )*
        }
    };
}

http_routes! {
    POST "/v1/sessions" => create_session,
    GET "/v1/sessions" => list_sessions,
    GET "/v1/sessions/{id}" => get_session,
    DELETE "/v1/sessions/{id}" => delete_session,
    POST "/v1/sessions/{id}/frames" => submit_frame,
    GET "/v1/sessions/{id}/graph" => get_graph,
    GET "/v1/sessions/{id}/decisions" => get_decisions,
    GET "/v1/sessions/{id}/map.png" => get_map,
    GET "/v1/sessions/{id}/export" => export_session,
    GET "/v1/sessions/{id}/events" => sse::session_events,
    POST "/v1/sessions/{id}/events/ticket" => sse::events_ticket,
    GET "/v1/llm" => llm_status,
    GET "/healthz" => healthz,
    GET "/readyz" => readyz,
    GET "/metrics" => metrics,
    GET "/" => super::dashboard::index,
    GET "/assets/{file}" => super::dashboard::asset,
    GET "/assets/session/{file}" => super::dashboard::session_asset,
    GET "/assets/vendor/{file}" => super::dashboard::vendor_asset,
}

pub fn router(state: AppState) -> Router {
    build_routes()
        .fallback(route_not_found)
        .method_not_allowed_fallback(method_not_allowed)
        .with_state(state)
}

async fn route_not_found(uri: axum::http::Uri) -> ApiError {
    ApiError::RouteNotFound(uri.path().to_string())
}

async fn method_not_allowed() -> ApiError {
    ApiError::MethodNotAllowed
}

#[tracing::instrument(skip_all, fields(goal = %req.goal))]
async fn create_session(
    State(st): State<AppState>,
    Extension(who): Extension<Principal>,
    ApiJson(req): ApiJson<CreateSessionRequest>,
) -> Result<Response, ApiError> {
    who.check(Access::CreateSession, None)?;
    let info = st
        .registry
        .create(&req, creator(&who))
        .await
        .map_err(|e| ApiError::from_create(e, st.retry_after_s()))?;
    let mut headers = HeaderMap::new();
    if let Ok(v) = HeaderValue::from_str(&format!("/v1/sessions/{}", info.session_id)) {
        headers.insert(header::LOCATION, v);
    }
    Ok((StatusCode::CREATED, headers, axum::Json(info)).into_response())
}

/// The query string as name → value; a string that is not one is a 400.
type QueryParams = Result<Query<HashMap<String, String>>, QueryRejection>;

fn query_params(q: QueryParams) -> Result<HashMap<String, String>, ApiError> {
    q.map(|Query(m)| m).map_err(|e| ApiError::Malformed {
        detail: format!("query string: {e}"),
        field: None,
    })
}

/// `name` parsed as `T`, or `None` when absent; a value that does not parse is a 400
/// naming `query.<name>`.
fn query_value<T: std::str::FromStr>(
    params: &HashMap<String, String>,
    name: &str,
    what: &str,
) -> Result<Option<T>, ApiError> {
    params
        .get(name)
        .map(|v| {
            v.parse::<T>().map_err(|_| ApiError::Malformed {
                detail: format!("{name} must be {what}, got {v:?}"),
                field: Some(format!("query.{name}")),
            })
        })
        .transpose()
}

async fn list_sessions(
    State(st): State<AppState>,
    Extension(who): Extension<Principal>,
    query: QueryParams,
) -> Result<axum::Json<SessionList>, ApiError> {
    who.check(Access::ListSessions, None)?;
    let params = query_params(query)?;
    let include_recent =
        query_value::<bool>(&params, "include_recent", "true or false")?.unwrap_or(false);
    let mut sessions = st
        .registry
        .list(include_recent)
        .await
        .map_err(|e| ApiError::from_session(e, st.retry_after_s()))?;
    sessions.retain(|s| who.sees(s.owner.as_deref()));
    Ok(axum::Json(SessionList { sessions }))
}

/// `GET /v1/sessions/{id}/decisions?after_seq=N&limit=M`: one page of the history.
#[tracing::instrument(skip_all, fields(session_id = %id))]
async fn get_decisions(
    State(st): State<AppState>,
    Extension(who): Extension<Principal>,
    Path(id): Path<String>,
    query: QueryParams,
) -> Result<Response, ApiError> {
    st.authorize(&who, Access::ReadSession, &id).await?;
    let params = query_params(query)?;
    let after_seq = query_value::<u64>(&params, "after_seq", "a non-negative integer")?;
    let limit = query_value::<usize>(&params, "limit", "an integer")?.unwrap_or(DEFAULT_PAGE);
    if !(1..=MAX_PAGE).contains(&limit) {
        return Err(ApiError::Malformed {
            detail: format!("limit must be between 1 and {MAX_PAGE}, got {limit}"),
            field: Some("query.limit".to_string()),
        });
    }
    let page = st
        .registry
        .decisions(&id, after_seq, limit)
        .await
        .map_err(|e| ApiError::from_session(e, st.retry_after_s()))?;
    Ok(axum::Json(page).into_response())
}

#[tracing::instrument(skip_all, fields(session_id = %id))]
async fn get_session(
    State(st): State<AppState>,
    Extension(who): Extension<Principal>,
    Path(id): Path<String>,
) -> Result<Response, ApiError> {
    st.authorize(&who, Access::ReadSession, &id).await?;
    let handle = st
        .registry
        .get(&id)
        .map_err(|e| ApiError::from_session(e, st.retry_after_s()))?;
    Ok(axum::Json(handle.info()).into_response())
}

#[tracing::instrument(skip_all, fields(session_id = %id))]
async fn delete_session(
    State(st): State<AppState>,
    Extension(who): Extension<Principal>,
    Path(id): Path<String>,
) -> Result<StatusCode, ApiError> {
    st.authorize(&who, Access::DeleteSession, &id).await?;
    st.registry
        .delete(&id)
        .await
        .map_err(|e| ApiError::from_session(e, st.retry_after_s()))?;
    Ok(StatusCode::NO_CONTENT)
}

/// `GET /v1/sessions/{id}/export`: the session as a bag (newline-delimited JSON, see
/// `session::bag`), streamed from the store as it is read. A store error after the first
/// line ends the body early; the header's frame count tells a reader it is short.
#[tracing::instrument(skip_all, fields(session_id = %id))]
async fn export_session(
    State(st): State<AppState>,
    Extension(who): Extension<Principal>,
    Path(id): Path<String>,
) -> Result<Response, ApiError> {
    use futures::StreamExt;
    st.authorize(&who, Access::ReadSession, &id).await?;
    let lines = st
        .registry
        .export(&id)
        .await
        .map_err(|e| ApiError::from_session(e, st.retry_after_s()))?;
    let session_id = id.clone();
    let body = axum::body::Body::from_stream(lines.map(move |line| {
        line.map(bytes::Bytes::from).map_err(|e| {
            tracing::warn!(session_id = %session_id, error = %e, "export cut short");
            std::io::Error::other(e.to_string())
        })
    }));
    let mut headers = HeaderMap::new();
    headers.insert(
        header::CONTENT_TYPE,
        HeaderValue::from_static("application/x-ndjson"),
    );
    // The id is 32 hex digits (checked by the lookup above), so it is a safe file name.
    if let Ok(v) = HeaderValue::from_str(&format!("attachment; filename=\"sgnav-{id}.bag.ndjson\""))
    {
        headers.insert(header::CONTENT_DISPOSITION, v);
    }
    Ok((headers, body).into_response())
}

/// Admission comes first, before the body is read: a busy session costs an overloaded
/// server nothing but this check. The body is read here; parsing it (a 640×480 frame is
/// a few hundred kilobytes of JSON) runs on the compute pool with the frame's decoding,
/// in the session's turn.
#[tracing::instrument(skip_all, fields(session_id = %id, seq))]
async fn submit_frame(
    State(st): State<AppState>,
    Extension(who): Extension<Principal>,
    Path(id): Path<String>,
    request: axum::extract::Request,
) -> Result<Response, ApiError> {
    authorize_frame(&st.registry, &who, &id).await?;
    let admission = st
        .registry
        .admit(&id)
        .map_err(|e| ApiError::from_session(e, st.retry_after_s()))?;
    let body = read_body(request).await?;
    let decision = st
        .registry
        .submit_parsed(admission, move || parse_frame(&body))
        .await
        .map_err(|e| match e {
            SubmitError::Parse(e) => e,
            SubmitError::Frame(e) => ApiError::from_frame(e, st.retry_after_s()),
        })?;
    tracing::Span::current().record("seq", decision.seq);
    Ok(axum::Json(decision.as_ref()).into_response())
}

/// A frame's JSON body as the navigator's input (runs on a compute thread).
fn parse_frame(body: &[u8]) -> Result<sgnav_core::perception::RawFrame, ApiError> {
    let frame: FrameJson = super::json::parse(body)?;
    raw_frame(frame).map_err(|(field, detail)| ApiError::Invalid {
        detail: format!("{field}: {detail}"),
        field: Some(field.to_string()),
    })
}

#[tracing::instrument(skip_all, fields(session_id = %id))]
async fn get_graph(
    State(st): State<AppState>,
    Extension(who): Extension<Principal>,
    Path(id): Path<String>,
    query: QueryParams,
) -> Result<Response, ApiError> {
    st.authorize(&who, Access::ReadSession, &id).await?;
    let params = query_params(query)?;
    let reject = |e| ApiError::from_session(e, st.retry_after_s());
    match query_value::<u64>(&params, "version", "a non-negative integer")? {
        Some(v) => {
            let graph = st.registry.graph_at(&id, v).map_err(reject)?;
            Ok(axum::Json(graph.as_ref()).into_response())
        }
        None => {
            let graph = st.registry.graph(&id).map_err(reject)?;
            Ok(axum::Json(graph.as_ref()).into_response())
        }
    }
}

#[tracing::instrument(skip_all, fields(session_id = %id))]
async fn get_map(
    State(st): State<AppState>,
    Extension(who): Extension<Principal>,
    Path(id): Path<String>,
    query: QueryParams,
) -> Result<Response, ApiError> {
    st.authorize(&who, Access::ReadSession, &id).await?;
    let params = query_params(query)?;
    let reject = |e| ApiError::from_session(e, st.retry_after_s());
    let mut headers = HeaderMap::new();
    let map = match query_value::<u64>(&params, "step", "a non-negative integer")? {
        Some(step) => {
            let snap = st.registry.map_at(&id, step).map_err(reject)?;
            headers.insert("x-sgnav-map-step", HeaderValue::from(snap.step));
            snap.map
        }
        None => st.registry.map_image(&id).await.map_err(reject)?,
    };
    headers.insert(header::CONTENT_TYPE, HeaderValue::from_static("image/png"));
    headers.insert(header::CACHE_CONTROL, HeaderValue::from_static("no-store"));
    for (name, value) in [
        ("x-sgnav-origin-x-m", map.origin_x_m),
        ("x-sgnav-origin-y-m", map.origin_y_m),
        ("x-sgnav-cell-m", map.cell_m),
    ] {
        if let Ok(v) = HeaderValue::from_str(&value.to_string()) {
            headers.insert(name, v);
        }
    }
    Ok((headers, map.png).into_response())
}

fn storage_name(st: &AppState) -> &'static str {
    st.registry
        .storage()
        .map_or("none", |s| s.backend().as_str())
}

/// Liveness: the process serves requests (the store is not asked, so a database outage
/// does not get the pod restarted).
async fn healthz(State(st): State<AppState>) -> axum::Json<Health> {
    axum::Json(Health {
        status: "ok",
        sessions: st.registry.len(),
        storage: storage_name(&st),
    })
}

/// Readiness: not draining, and the store answers (503 `storage-unavailable` when it
/// does not, so a proxy sends new work elsewhere).
async fn readyz(State(st): State<AppState>) -> Response {
    if st.registry.is_draining() {
        return ApiError::Draining.into_response();
    }
    if let Some(storage) = st.registry.storage()
        && let Err(e) = storage.health().await
    {
        return ApiError::StorageUnavailable(e.to_string()).into_response();
    }
    axum::Json(Health {
        status: "ready",
        sessions: st.registry.len(),
        storage: storage_name(&st),
    })
    .into_response()
}

/// The shared LLM pool: endpoints and breakers, queue depth, caches, and per-session
/// counters (the fairness view).
#[derive(serde::Serialize)]
struct LlmStatus {
    enabled: bool,
    #[serde(flatten)]
    pool: Option<crate::llm::PoolStatus>,
}

async fn llm_status(
    State(st): State<AppState>,
    Extension(who): Extension<Principal>,
) -> Result<axum::Json<LlmStatus>, ApiError> {
    who.check(Access::ReadLlm, None)?;
    let pool = st.registry.llm().map(|p| p.status());
    Ok(axum::Json(LlmStatus {
        enabled: pool.is_some(),
        pool,
    }))
}

/// Open with `auth.metrics = "open"` (the layer then attaches no principal); otherwise
/// a viewer or admin key.
async fn metrics(State(st): State<AppState>, who: Option<Extension<Principal>>) -> Response {
    if let Some(Extension(who)) = who
        && let Err(e) = who.check(Access::ReadMetrics, None)
    {
        return ApiError::from(e).into_response();
    }
    (
        [(
            header::CONTENT_TYPE,
            "application/openmetrics-text; version=1.0.0; charset=utf-8",
        )],
        st.registry.metrics().encode(),
    )
        .into_response()
}
