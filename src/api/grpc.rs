//! `sgnav.v1.Navigator` over tonic: the same registry calls as HTTP, plus the
//! bidirectional `Navigate` stream.

use super::auth::{authorize_frame, authorize_session, creator};
use super::error::ApiError;
use super::grpc_convert as conv;
use super::pb;
use super::pb::navigator_server::Navigator;
use crate::auth::{Access, Principal};
use crate::metrics::RejectLabels;
use crate::session::Registry;
use crate::session::history::{DEFAULT_PAGE, MAX_PAGE};
use futures::Stream;
use std::pin::Pin;
use std::sync::Arc;
use tokio_stream::StreamExt;
use tonic::{Request, Response, Status, Streaming};

pub struct NavigatorService {
    pub registry: Arc<Registry>,
}

/// The caller the authentication layer attached to the request.
fn principal<T>(request: &Request<T>) -> Result<Principal, Status> {
    request
        .extensions()
        .get::<Principal>()
        .cloned()
        .ok_or_else(|| ApiError::Unauthenticated("no caller identity".to_string()).to_status())
}

impl NavigatorService {
    /// Restores the session from the store first if this process does not have it, and
    /// checks that `who` may do `access` on it.
    async fn authorize(&self, who: &Principal, access: Access, id: &str) -> Result<(), Status> {
        authorize_session(&self.registry, who, access, id)
            .await
            .map_err(|e| self.reject(e))
    }

    fn check(&self, who: &Principal, access: Access) -> Result<(), Status> {
        who.check(access, None)
            .map_err(|e| self.reject(ApiError::from(e)))
    }

    fn retry_after_s(&self) -> u32 {
        self.registry.config().session.retry_after_s
    }

    fn reject(&self, e: ApiError) -> Status {
        self.registry
            .metrics()
            .rejected
            .get_or_create(&RejectLabels {
                problem: e.slug(),
                transport: "grpc",
            })
            .inc();
        e.to_status()
    }
}

type NavigateStream = Pin<Box<dyn Stream<Item = Result<pb::NavigateResponse, Status>> + Send>>;

fn problem(e: &ApiError) -> pb::Problem {
    let p = e.problem();
    pb::Problem {
        r#type: p.problem_type,
        title: p.title,
        status: u32::from(p.status),
        detail: p.detail,
        field: p.field,
    }
}

#[tonic::async_trait]
impl Navigator for NavigatorService {
    async fn create_session(
        &self,
        request: Request<pb::CreateSessionRequest>,
    ) -> Result<Response<pb::Session>, Status> {
        let who = principal(&request)?;
        self.check(&who, Access::CreateSession)?;
        let req = conv::create_request(request.into_inner());
        let info = self
            .registry
            .create(&req, creator(&who))
            .await
            .map_err(|e| self.reject(ApiError::from_create(e, self.retry_after_s())))?;
        Ok(Response::new(conv::session(&info)))
    }

    async fn get_session(
        &self,
        request: Request<pb::GetSessionRequest>,
    ) -> Result<Response<pb::Session>, Status> {
        let who = principal(&request)?;
        let id = request.into_inner().session_id;
        self.authorize(&who, Access::ReadSession, &id).await?;
        let handle = self
            .registry
            .get(&id)
            .map_err(|e| self.reject(ApiError::from_session(e, self.retry_after_s())))?;
        Ok(Response::new(conv::session(&handle.info())))
    }

    async fn list_sessions(
        &self,
        request: Request<pb::ListSessionsRequest>,
    ) -> Result<Response<pb::ListSessionsResponse>, Status> {
        let who = principal(&request)?;
        self.check(&who, Access::ListSessions)?;
        let include_recent = request.into_inner().include_recent;
        let sessions = self
            .registry
            .list(include_recent)
            .await
            .map_err(|e| self.reject(ApiError::from_session(e, self.retry_after_s())))?
            .iter()
            .filter(|s| who.sees(s.owner.as_deref()))
            .map(conv::session)
            .collect();
        Ok(Response::new(pb::ListSessionsResponse { sessions }))
    }

    async fn delete_session(
        &self,
        request: Request<pb::DeleteSessionRequest>,
    ) -> Result<Response<pb::DeleteSessionResponse>, Status> {
        let who = principal(&request)?;
        let id = request.into_inner().session_id;
        self.authorize(&who, Access::DeleteSession, &id).await?;
        self.registry
            .delete(&id)
            .await
            .map_err(|e| self.reject(ApiError::from_session(e, self.retry_after_s())))?;
        Ok(Response::new(pb::DeleteSessionResponse { session_id: id }))
    }

    #[tracing::instrument(skip_all, fields(session_id))]
    async fn submit_frame(
        &self,
        request: Request<pb::SubmitFrameRequest>,
    ) -> Result<Response<pb::Decision>, Status> {
        let who = principal(&request)?;
        let req = request.into_inner();
        tracing::Span::current().record("session_id", req.session_id.as_str());
        authorize_frame(&self.registry, &who, &req.session_id)
            .await
            .map_err(|e| self.reject(e))?;
        let frame = req.frame.ok_or_else(|| {
            self.reject(ApiError::Malformed {
                detail: "frame is required".to_string(),
                field: Some("frame".to_string()),
            })
        })?;
        let raw = conv::raw_frame(frame);
        let decision = self
            .registry
            .submit_frame(&req.session_id, raw)
            .await
            .map_err(|e| self.reject(ApiError::from_frame(e, self.retry_after_s())))?;
        Ok(Response::new(conv::decision(&decision)))
    }

    async fn get_graph(
        &self,
        request: Request<pb::GetGraphRequest>,
    ) -> Result<Response<pb::SceneGraph>, Status> {
        let who = principal(&request)?;
        let req = request.into_inner();
        self.authorize(&who, Access::ReadSession, &req.session_id)
            .await?;
        let reject = |e| self.reject(ApiError::from_session(e, self.retry_after_s()));
        let graph = match req.version {
            Some(v) => conv::graph(&*self.registry.graph_at(&req.session_id, v).map_err(reject)?),
            None => conv::graph(&*self.registry.graph(&req.session_id).map_err(reject)?),
        };
        Ok(Response::new(graph))
    }

    async fn list_decisions(
        &self,
        request: Request<pb::ListDecisionsRequest>,
    ) -> Result<Response<pb::ListDecisionsResponse>, Status> {
        let who = principal(&request)?;
        let req = request.into_inner();
        let limit = match req.limit {
            None => DEFAULT_PAGE,
            Some(n) if n >= 1 && (n as usize) <= MAX_PAGE => n as usize,
            Some(n) => {
                return Err(self.reject(ApiError::Invalid {
                    detail: format!("limit must be between 1 and {MAX_PAGE}, got {n}"),
                    field: Some("limit".to_string()),
                }));
            }
        };
        self.authorize(&who, Access::ReadSession, &req.session_id)
            .await?;
        let page = self
            .registry
            .decisions(&req.session_id, req.after_seq, limit)
            .await
            .map_err(|e| self.reject(ApiError::from_session(e, self.retry_after_s())))?;
        Ok(Response::new(conv::decision_page(&page)))
    }

    async fn get_map(
        &self,
        request: Request<pb::GetMapRequest>,
    ) -> Result<Response<pb::MapImage>, Status> {
        let who = principal(&request)?;
        let req = request.into_inner();
        self.authorize(&who, Access::ReadSession, &req.session_id)
            .await?;
        let reject = |e| self.reject(ApiError::from_session(e, self.retry_after_s()));
        let map = match req.step {
            Some(step) => {
                let snap = self
                    .registry
                    .map_at(&req.session_id, step)
                    .map_err(reject)?;
                pb::MapImage {
                    step: Some(snap.step),
                    ..conv::map_image(snap.map)
                }
            }
            None => conv::map_image(
                self.registry
                    .map_image(&req.session_id)
                    .await
                    .map_err(reject)?,
            ),
        };
        Ok(Response::new(map))
    }

    type NavigateStream = NavigateStream;

    /// Frames are handled strictly in arrival order, one at a time per stream, which is
    /// what a robot driving one session wants; a rejected frame is answered in-band.
    async fn navigate(
        &self,
        request: Request<Streaming<pb::NavigateRequest>>,
    ) -> Result<Response<Self::NavigateStream>, Status> {
        let who = principal(&request)?;
        let mut inbound = request.into_inner();
        let registry = self.registry.clone();
        let shutdown = registry.streams_token();
        let retry_after_s = self.retry_after_s();
        let out = async_stream::stream! {
            loop {
                let next = tokio::select! {
                    _ = shutdown.cancelled() => break,
                    next = inbound.next() => next,
                };
                let req = match next {
                    None => break,
                    Some(Err(status)) => {
                        tracing::debug!(%status, "navigate stream ended by client error");
                        break;
                    }
                    Some(Ok(req)) => req,
                };
                let Some(frame) = req.frame else {
                    let e = ApiError::Malformed { detail: "frame is required".to_string(), field: Some("frame".to_string()) };
                    yield Ok(pb::NavigateResponse { seq: 0, result: Some(pb::navigate_response::Result::Problem(problem(&e))) });
                    continue;
                };
                let seq = frame.seq;
                if let Err(e) = authorize_frame(&registry, &who, &req.session_id).await {
                    registry.metrics().rejected.get_or_create(&RejectLabels { problem: e.slug(), transport: "grpc" }).inc();
                    yield Ok(pb::NavigateResponse { seq, result: Some(pb::navigate_response::Result::Problem(problem(&e))) });
                    continue;
                }
                let raw = conv::raw_frame(frame);
                let result = match registry.submit_frame(&req.session_id, raw).await {
                    Ok(d) => pb::navigate_response::Result::Decision(conv::decision(&d)),
                    Err(e) => {
                        let e = ApiError::from_frame(e, retry_after_s);
                        registry.metrics().rejected.get_or_create(&RejectLabels { problem: e.slug(), transport: "grpc" }).inc();
                        pb::navigate_response::Result::Problem(problem(&e))
                    }
                };
                yield Ok(pb::NavigateResponse { seq, result: Some(result) });
            }
        };
        Ok(Response::new(Box::pin(out)))
    }
}
