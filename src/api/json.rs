//! JSON request bodies with every failure mapped to a problem response: serde errors are
//! 400 with the offending path, an oversize body is 413.
//!
//! Python's `json.dumps` writes `NaN` and `Infinity` bare, which is not JSON. Rather than
//! answering a robot's NaN pose with a parse error, such tokens are read as `null`, which
//! the numeric fields of the contract then reject as "not a finite number" (422).

use super::error::ApiError;
use axum::body::Bytes;
use axum::extract::{FromRequest, Request};
use serde::de::DeserializeOwned;

pub struct ApiJson<T>(pub T);

impl<S, T> FromRequest<S> for ApiJson<T>
where
    S: Send + Sync,
    T: DeserializeOwned,
{
    type Rejection = ApiError;

    async fn from_request(req: Request, _state: &S) -> Result<Self, Self::Rejection> {
        let bytes = read_body(req).await?;
        parse(&bytes).map(ApiJson)
    }
}

/// The request's body, within the configured limit; parsing is left to the caller (the
/// frame route parses on the compute pool).
pub async fn read_body(req: Request) -> Result<Bytes, ApiError> {
    Bytes::from_request(req, &()).await.map_err(|rejection| {
        if rejection.status() == axum::http::StatusCode::PAYLOAD_TOO_LARGE {
            ApiError::PayloadTooLarge {
                limit_bytes: body_limit_hint(),
            }
        } else {
            ApiError::Malformed {
                detail: format!("could not read the request body: {rejection}"),
                field: None,
            }
        }
    })
}

static BODY_LIMIT: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);

/// Records the configured body limit so 413 answers can state it.
pub fn set_body_limit_hint(limit_bytes: usize) {
    BODY_LIMIT.store(limit_bytes, std::sync::atomic::Ordering::Relaxed);
}

fn body_limit_hint() -> usize {
    BODY_LIMIT.load(std::sync::atomic::Ordering::Relaxed)
}

pub fn parse<T: DeserializeOwned>(bytes: &[u8]) -> Result<T, ApiError> {
    match from_slice(bytes) {
        Ok(v) => Ok(v),
        Err(first) => match non_finite_as_null(bytes) {
            Some(rewritten) => from_slice(&rewritten),
            None => Err(first),
        },
    }
}

fn from_slice<T: DeserializeOwned>(bytes: &[u8]) -> Result<T, ApiError> {
    let de = &mut serde_json::Deserializer::from_slice(bytes);
    serde_path_to_error::deserialize(de).map_err(|e| {
        let path = e.path().to_string();
        let inner = e.into_inner();
        // A syntax error has no meaningful field path.
        let field = if path.is_empty() || path == "." || inner.is_syntax() || inner.is_eof() {
            None
        } else {
            Some(path)
        };
        ApiError::Malformed {
            detail: match &field {
                Some(f) => format!("{f}: {inner}"),
                None => format!("request body is not valid JSON for this route: {inner}"),
            },
            field,
        }
    })
}

/// Replaces bare `NaN`, `Infinity` and `-Infinity` outside strings with `null`; `None` if
/// there were none, so ordinary syntax errors keep their original message.
fn non_finite_as_null(bytes: &[u8]) -> Option<Vec<u8>> {
    let mut out = Vec::with_capacity(bytes.len());
    let mut in_string = false;
    let mut escaped = false;
    let mut replaced = false;
    let mut rest = bytes;
    while let [b, tail @ ..] = rest {
        let b = *b;
        if in_string {
            out.push(b);
            if escaped {
                escaped = false;
            } else if b == b'\\' {
                escaped = true;
            } else if b == b'"' {
                in_string = false;
            }
            rest = tail;
            continue;
        }
        let token = [&b"NaN"[..], b"Infinity", b"-Infinity"]
            .into_iter()
            .find(|t| rest.starts_with(t));
        if let Some(t) = token {
            out.extend_from_slice(b"null");
            replaced = true;
            rest = rest.get(t.len()..).unwrap_or_default();
            continue;
        }
        if b == b'"' {
            in_string = true;
        }
        out.push(b);
        rest = tail;
    }
    replaced.then_some(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(serde::Deserialize, Debug)]
    struct P {
        x: Vec<Option<f64>>,
        s: String,
    }

    #[test]
    fn nan_tokens_become_null_outside_strings() {
        let p: P = parse(br#"{"x":[NaN, 1.0, -Infinity], "s":"NaN"}"#).unwrap();
        assert_eq!(p.x[0], None);
        assert_eq!(p.x[1], Some(1.0));
        assert_eq!(p.x[2], None);
        assert_eq!(p.s, "NaN");
    }

    #[test]
    fn errors_name_the_field() {
        let e = parse::<P>(br#"{"x":[1.0], "s": 3}"#).unwrap_err();
        match e {
            ApiError::Malformed { field, .. } => assert_eq!(field.as_deref(), Some("s")),
            other => panic!("{other:?}"),
        }
        assert!(matches!(
            parse::<P>(b"{not json"),
            Err(ApiError::Malformed { field: None, .. })
        ));
    }
}
