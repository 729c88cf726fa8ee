//! The API's one error type and its one mapping to HTTP status, RFC 9457 problem type and
//! gRPC code. Every layer's error converts into it exactly once, here.

use crate::session::{CreateError, FrameError, SessionError, SpecError};
use axum::http::{HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};
use sgnav_core::perception::{InputErrorKind, PerceptionError};

#[derive(Debug, Clone, thiserror::Error, PartialEq)]
pub enum ApiError {
    #[error("{detail}")]
    Malformed {
        detail: String,
        field: Option<String>,
    },
    #[error("request body is larger than the limit of {limit_bytes} bytes")]
    PayloadTooLarge { limit_bytes: usize },
    #[error("{detail}")]
    Invalid {
        detail: String,
        field: Option<String>,
    },
    #[error("{detail}")]
    Unsupported {
        detail: String,
        field: Option<String>,
    },
    /// No API key, or one that is not configured.
    #[error("{0}")]
    Unauthenticated(String),
    /// A valid key whose role, or ownership of the session, does not allow the request.
    #[error("{0}")]
    Forbidden(String),
    #[error("{0}")]
    SessionNotFound(String),
    #[error("{0}")]
    SnapshotGone(String),
    #[error("no route for {0}")]
    RouteNotFound(String),
    #[error("method not allowed for this route")]
    MethodNotAllowed,
    #[error("{0}")]
    StaleSequence(String),
    #[error("{detail}")]
    SessionBusy { detail: String, retry_after_s: u32 },
    #[error("{detail}")]
    TooManySessions { detail: String, retry_after_s: u32 },
    /// The key is over one of its quotas (sessions or frame rate); other keys are not.
    #[error("{detail}")]
    QuotaExceeded { detail: String, retry_after_s: u32 },
    #[error("the server is shutting down; retry against another instance")]
    Draining,
    #[error("{0}")]
    StorageUnavailable(String),
    /// Another node of the cluster owns the session; the proxy routes the retry there, or
    /// this node takes it over once the owner's lease runs out.
    #[error("{detail}")]
    OwnedElsewhere { detail: String, retry_after_s: u32 },
    #[error("{0}")]
    SessionFailed(String),
    #[error("{0}")]
    Internal(String),
}

pub use sgnav_client::wire::{PROBLEM_TYPE_PREFIX, Problem};

impl ApiError {
    pub fn status(&self) -> StatusCode {
        match self {
            Self::Malformed { .. } => StatusCode::BAD_REQUEST,
            Self::Unauthenticated(_) => StatusCode::UNAUTHORIZED,
            Self::Forbidden(_) => StatusCode::FORBIDDEN,
            Self::PayloadTooLarge { .. } => StatusCode::PAYLOAD_TOO_LARGE,
            Self::Invalid { .. } | Self::Unsupported { .. } => StatusCode::UNPROCESSABLE_ENTITY,
            Self::SessionNotFound(_) | Self::RouteNotFound(_) | Self::SnapshotGone(_) => {
                StatusCode::NOT_FOUND
            }
            Self::MethodNotAllowed => StatusCode::METHOD_NOT_ALLOWED,
            Self::StaleSequence(_) => StatusCode::CONFLICT,
            Self::SessionBusy { .. }
            | Self::TooManySessions { .. }
            | Self::QuotaExceeded { .. } => StatusCode::TOO_MANY_REQUESTS,
            Self::Draining | Self::StorageUnavailable(_) | Self::OwnedElsewhere { .. } => {
                StatusCode::SERVICE_UNAVAILABLE
            }
            Self::SessionFailed(_) | Self::Internal(_) => StatusCode::INTERNAL_SERVER_ERROR,
        }
    }

    /// Stable machine-readable slug; `type` is [`PROBLEM_TYPE_PREFIX`] + slug.
    pub fn slug(&self) -> &'static str {
        match self {
            Self::Malformed { .. } => "malformed-request",
            Self::Unauthenticated(_) => "unauthenticated",
            Self::Forbidden(_) => "forbidden",
            Self::PayloadTooLarge { .. } => "payload-too-large",
            Self::Invalid { .. } => "invalid-input",
            Self::Unsupported { .. } => "unsupported-option",
            Self::SessionNotFound(_) => "session-not-found",
            Self::SnapshotGone(_) => "snapshot-gone",
            Self::RouteNotFound(_) => "route-not-found",
            Self::MethodNotAllowed => "method-not-allowed",
            Self::StaleSequence(_) => "stale-sequence",
            Self::SessionBusy { .. } => "session-busy",
            Self::TooManySessions { .. } => "too-many-sessions",
            Self::QuotaExceeded { .. } => "quota-exceeded",
            Self::Draining => "draining",
            Self::StorageUnavailable(_) => "storage-unavailable",
            Self::OwnedElsewhere { .. } => "session-owned-elsewhere",
            Self::SessionFailed(_) => "session-failed",
            Self::Internal(_) => "internal",
        }
    }

    pub fn title(&self) -> &'static str {
        match self {
            Self::Malformed { .. } => "Malformed request",
            Self::Unauthenticated(_) => "Authentication required",
            Self::Forbidden(_) => "Forbidden",
            Self::PayloadTooLarge { .. } => "Payload too large",
            Self::Invalid { .. } => "Invalid input",
            Self::Unsupported { .. } => "Unsupported option",
            Self::SessionNotFound(_) => "Session not found",
            Self::SnapshotGone(_) => "Snapshot no longer kept",
            Self::RouteNotFound(_) => "Route not found",
            Self::MethodNotAllowed => "Method not allowed",
            Self::StaleSequence(_) => "Stale frame sequence number",
            Self::SessionBusy { .. } => "Session busy",
            Self::TooManySessions { .. } => "Too many sessions",
            Self::QuotaExceeded { .. } => "Quota exceeded",
            Self::Draining => "Server draining",
            Self::StorageUnavailable(_) => "Storage unavailable",
            Self::OwnedElsewhere { .. } => "Session owned by another node",
            Self::SessionFailed(_) => "Session failed",
            Self::Internal(_) => "Internal error",
        }
    }

    pub fn grpc_code(&self) -> tonic::Code {
        use tonic::Code;
        match self {
            Self::Malformed { .. } | Self::Invalid { .. } => Code::InvalidArgument,
            Self::Unauthenticated(_) => Code::Unauthenticated,
            Self::Forbidden(_) => Code::PermissionDenied,
            Self::Unsupported { .. } => Code::Unimplemented,
            Self::PayloadTooLarge { .. } => Code::OutOfRange,
            Self::SessionNotFound(_) | Self::RouteNotFound(_) | Self::SnapshotGone(_) => {
                Code::NotFound
            }
            Self::MethodNotAllowed => Code::Unimplemented,
            Self::StaleSequence(_) => Code::Aborted,
            Self::SessionBusy { .. }
            | Self::TooManySessions { .. }
            | Self::QuotaExceeded { .. } => Code::ResourceExhausted,
            Self::Draining | Self::StorageUnavailable(_) | Self::OwnedElsewhere { .. } => {
                Code::Unavailable
            }
            Self::SessionFailed(_) | Self::Internal(_) => Code::Internal,
        }
    }

    fn field(&self) -> Option<String> {
        match self {
            Self::Malformed { field, .. }
            | Self::Invalid { field, .. }
            | Self::Unsupported { field, .. } => field.clone(),
            _ => None,
        }
    }

    fn retry_after_s(&self) -> Option<u32> {
        match self {
            Self::SessionBusy { retry_after_s, .. }
            | Self::TooManySessions { retry_after_s, .. }
            | Self::QuotaExceeded { retry_after_s, .. }
            | Self::OwnedElsewhere { retry_after_s, .. } => Some(*retry_after_s),
            Self::Draining | Self::StorageUnavailable(_) => Some(1),
            _ => None,
        }
    }

    pub fn problem(&self) -> Problem {
        Problem {
            problem_type: format!("{PROBLEM_TYPE_PREFIX}{}", self.slug()),
            title: self.title().to_string(),
            status: self.status().as_u16(),
            detail: self.to_string(),
            field: self.field(),
        }
    }

    pub fn to_status(&self) -> tonic::Status {
        let mut status = tonic::Status::new(self.grpc_code(), self.to_string());
        if let Ok(v) = format!("{PROBLEM_TYPE_PREFIX}{}", self.slug()).parse() {
            status.metadata_mut().insert("sgnav-problem-type", v);
        }
        if let Some(field) = self.field()
            && let Ok(v) = field.parse()
        {
            status.metadata_mut().insert("sgnav-problem-field", v);
        }
        if let Some(s) = self.retry_after_s()
            && let Ok(v) = s.to_string().parse()
        {
            status.metadata_mut().insert("retry-after", v);
        }
        status
    }

    pub fn from_session(e: SessionError, retry_after_s: u32) -> Self {
        match e {
            SessionError::NotFound(_) | SessionError::Closed(_) => {
                Self::SessionNotFound(e.to_string())
            }
            SessionError::Busy { .. } => Self::SessionBusy {
                detail: e.to_string(),
                retry_after_s,
            },
            SessionError::StaleSequence { .. } => Self::StaleSequence(e.to_string()),
            SessionError::Failed { .. } => Self::SessionFailed(e.to_string()),
            SessionError::TooManySessions(_) => Self::TooManySessions {
                detail: e.to_string(),
                retry_after_s,
            },
            SessionError::OwnerQuota { .. } => Self::QuotaExceeded {
                detail: e.to_string(),
                retry_after_s,
            },
            SessionError::Draining => Self::Draining,
            SessionError::Storage(_) => Self::StorageUnavailable(e.to_string()),
            SessionError::SnapshotGone(_) => Self::SnapshotGone(e.to_string()),
            SessionError::NotRecorded => Self::Unsupported {
                detail: e.to_string(),
                field: None,
            },
            SessionError::OwnedElsewhere { retry_after_s, .. } => Self::OwnedElsewhere {
                detail: e.to_string(),
                retry_after_s,
            },
        }
    }

    pub fn from_frame(e: FrameError, retry_after_s: u32) -> Self {
        match e {
            FrameError::Input(p) => Self::from(p),
            FrameError::Session(s) => Self::from_session(s, retry_after_s),
            e @ FrameError::SeqOutOfRange(_) => Self::Invalid {
                detail: e.to_string(),
                field: Some("seq".to_string()),
            },
            // Already logged under its incident id by the registry.
            FrameError::Internal(detail) => Self::Internal(detail),
        }
    }

    pub fn from_create(e: CreateError, retry_after_s: u32) -> Self {
        match e {
            CreateError::Spec(s) => Self::from(s),
            CreateError::Session(s) => Self::from_session(s, retry_after_s),
            CreateError::Internal(s) => Self::internal(s),
        }
    }
}

impl ApiError {
    /// An internal error as clients see it: a generic detail with an incident id; the
    /// full `error` is logged under the same id.
    pub fn internal(error: impl std::fmt::Display) -> Self {
        let incident = crate::incident::new_id();
        tracing::error!(%incident, error = %error, "internal error answered 500");
        Self::Internal(format!(
            "internal error (incident {incident}); the service's log has the details"
        ))
    }

    /// A frame over its key's rate: `wait_s` until the next one is allowed.
    pub fn frame_rate(who: &crate::auth::Principal, wait_s: f64) -> Self {
        Self::QuotaExceeded {
            detail: format!(
                "key {:?} is over its frame rate of {} per second; retry in {:.2} s",
                who.name, who.quota.frames_per_s, wait_s
            ),
            retry_after_s: wait_s.ceil().clamp(1.0, f64::from(u32::MAX)) as u32,
        }
    }
}

impl From<crate::auth::Denied> for ApiError {
    fn from(e: crate::auth::Denied) -> Self {
        match e {
            crate::auth::Denied::Unauthenticated(s) => Self::Unauthenticated(s),
            crate::auth::Denied::Forbidden(s) => Self::Forbidden(s),
        }
    }
}

impl From<PerceptionError> for ApiError {
    fn from(e: PerceptionError) -> Self {
        let field = Some(e.field().to_string());
        let detail = e.to_string();
        match e.kind() {
            InputErrorKind::Malformed => Self::Malformed { detail, field },
            InputErrorKind::Invalid => Self::Invalid { detail, field },
        }
    }
}

impl From<SpecError> for ApiError {
    fn from(e: SpecError) -> Self {
        let field = Some(e.field.to_string());
        let detail = e.to_string();
        if e.unsupported {
            Self::Unsupported { detail, field }
        } else {
            Self::Invalid { detail, field }
        }
    }
}

/// Marks a response as a rejection so the metrics layer can count it by problem type.
#[derive(Debug, Clone, Copy)]
pub struct RejectedSlug(pub &'static str);

impl IntoResponse for ApiError {
    fn into_response(self) -> Response {
        let problem = self.problem();
        let body = serde_json::to_vec(&problem).unwrap_or_default();
        let mut resp = (self.status(), body).into_response();
        resp.headers_mut().insert(
            header::CONTENT_TYPE,
            HeaderValue::from_static("application/problem+json"),
        );
        if let Some(s) = self.retry_after_s()
            && let Ok(v) = HeaderValue::from_str(&s.to_string())
        {
            resp.headers_mut().insert(header::RETRY_AFTER, v);
        }
        if matches!(self, Self::Unauthenticated(_)) {
            resp.headers_mut().insert(
                header::WWW_AUTHENTICATE,
                HeaderValue::from_static("Bearer realm=\"sgnav\""),
            );
        }
        resp.extensions_mut().insert(RejectedSlug(self.slug()));
        resp
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn statuses_and_codes_line_up() {
        let busy = ApiError::SessionBusy {
            detail: "x".into(),
            retry_after_s: 2,
        };
        assert_eq!(busy.status(), StatusCode::TOO_MANY_REQUESTS);
        assert_eq!(busy.grpc_code(), tonic::Code::ResourceExhausted);
        let status = busy.to_status();
        assert_eq!(
            status
                .metadata()
                .get("retry-after")
                .and_then(|v| v.to_str().ok()),
            Some("2")
        );
        assert_eq!(
            status
                .metadata()
                .get("sgnav-problem-type")
                .and_then(|v| v.to_str().ok()),
            Some("urn:sgnav:problem:session-busy")
        );
        assert_eq!(
            ApiError::StaleSequence("s".into()).status(),
            StatusCode::CONFLICT
        );
        assert_eq!(ApiError::Draining.grpc_code(), tonic::Code::Unavailable);
        let p = ApiError::Invalid {
            detail: "bad".into(),
            field: Some("pose".into()),
        }
        .problem();
        assert_eq!(p.problem_type, "urn:sgnav:problem:invalid-input");
        assert_eq!(p.status, 422);
    }
}
