//! A Rust client of the public API over HTTP or gRPC, behind one interface: what the
//! simulator and the benchmarks use to play robots, and nothing but the documented
//! contract.

use crate::convert::{
    self, ConvertError, create_request_to_pb, graph_from_pb, problem_from_pb, session_from_pb,
};
use crate::pb;
use crate::pb::navigator_client::NavigatorClient;
use crate::wire::{
    CreateSessionRequest, Decision, DetectionJson, FrameJson, ImageJson, MaskJson, PoseJson,
    Problem, SceneGraph, SessionInfo,
};
use base64::Engine;
use sgnav_codec::Rle;
use tokio::sync::mpsc;
use tonic::transport::Channel;

#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Transport {
    Http,
    Grpc,
}

/// Why a call failed.
#[derive(Debug, thiserror::Error)]
pub enum ClientError {
    /// The service refused with a problem (HTTP problem+json, gRPC status or in-band).
    #[error("{}: {}", .0.problem_type, .0.detail)]
    Problem(Problem),
    /// No answer: connection, protocol or timeout.
    #[error("transport: {0}")]
    Transport(String),
    /// An answer that is not the contract.
    #[error("unexpected answer: {0}")]
    Decode(String),
}

impl From<ConvertError> for ClientError {
    fn from(e: ConvertError) -> Self {
        Self::Decode(e.to_string())
    }
}

impl From<reqwest::Error> for ClientError {
    fn from(e: reqwest::Error) -> Self {
        if e.is_decode() {
            Self::Decode(e.to_string())
        } else {
            Self::Transport(e.to_string())
        }
    }
}

/// A gRPC error status as the problem it carries (`sgnav-problem-type` metadata), or a
/// transport error when it carries none.
fn from_status(s: tonic::Status) -> ClientError {
    let meta = |k: &str| {
        s.metadata()
            .get(k)
            .and_then(|v| v.to_str().ok())
            .map(str::to_string)
    };
    match meta("sgnav-problem-type") {
        Some(problem_type) => ClientError::Problem(Problem {
            problem_type,
            title: String::new(),
            status: 0,
            detail: s.message().to_string(),
            field: meta("sgnav-problem-field"),
        }),
        None => ClientError::Transport(format!("{}: {}", s.code(), s.message())),
    }
}

/// An encoded image as it goes out (`encoding` names the payload, e.g. `f32_m`).
#[derive(Debug, Clone, PartialEq)]
pub struct EncodedImage {
    pub encoding: String,
    pub data: Vec<u8>,
}

#[derive(Debug, Clone, PartialEq)]
pub struct OutgoingDetection {
    pub label: String,
    pub score: f64,
    /// `[x0, y0, x1, y1]` pixels.
    pub bbox: Option<[f64; 4]>,
    pub mask: Option<Rle>,
}

/// One frame, encoded, independent of the transport.
#[derive(Debug, Clone, PartialEq)]
pub struct OutgoingFrame {
    pub seq: u64,
    pub timestamp_s: f64,
    pub position: [f64; 3],
    pub orientation_xyzw: [f64; 4],
    pub depth: EncodedImage,
    pub rgb: Option<EncodedImage>,
    pub detections: Vec<OutgoingDetection>,
}

impl OutgoingFrame {
    /// The HTTP body (`POST /v1/sessions/{id}/frames`).
    pub fn to_json(&self) -> FrameJson {
        let b64 = |bytes: &[u8]| base64::engine::general_purpose::STANDARD.encode(bytes);
        FrameJson {
            seq: self.seq,
            timestamp_s: Some(self.timestamp_s),
            pose: PoseJson {
                position: self.position.iter().map(|v| Some(*v)).collect(),
                orientation: self.orientation_xyzw.iter().map(|v| Some(*v)).collect(),
            },
            depth: ImageJson {
                encoding: self.depth.encoding.clone(),
                data: b64(&self.depth.data),
            },
            rgb: self.rgb.as_ref().map(|r| ImageJson {
                encoding: r.encoding.clone(),
                data: b64(&r.data),
            }),
            detections: self
                .detections
                .iter()
                .map(|d| DetectionJson {
                    label: d.label.clone(),
                    score: Some(d.score),
                    bbox: d.bbox.map(|b| b.iter().map(|v| Some(*v)).collect()),
                    mask: d.mask.as_ref().map(|m| MaskJson {
                        size: m.size,
                        counts: m.counts.clone(),
                    }),
                })
                .collect(),
        }
    }

    /// The gRPC message.
    pub fn to_pb(&self) -> pb::Frame {
        let image = |i: &EncodedImage| pb::Image {
            encoding: i.encoding.clone(),
            data: i.data.clone(),
        };
        pb::Frame {
            seq: self.seq,
            timestamp_s: self.timestamp_s,
            pose: Some(pb::Pose {
                position: self.position.to_vec(),
                orientation: self.orientation_xyzw.to_vec(),
            }),
            depth: Some(image(&self.depth)),
            rgb: self.rgb.as_ref().map(image),
            detections: self
                .detections
                .iter()
                .map(|d| pb::Detection {
                    label: d.label.clone(),
                    score: d.score,
                    bbox: d.bbox.map(|b| b.to_vec()).unwrap_or_default(),
                    mask: d.mask.as_ref().map(|m| pb::Mask {
                        size: m.size.to_vec(),
                        counts: m.counts.clone(),
                    }),
                })
                .collect(),
        }
    }
}

#[derive(Clone)]
pub enum Client {
    Http {
        client: reqwest::Client,
        base: String,
    },
    Grpc {
        client: NavigatorClient<Channel>,
    },
}

/// The problem a non-success HTTP answer carries, or a decode error naming the status.
async fn problem_of(resp: reqwest::Response) -> ClientError {
    let status = resp.status();
    match resp.json::<Problem>().await {
        Ok(p) => ClientError::Problem(p),
        Err(_) => ClientError::Decode(format!("status {status} without a problem body")),
    }
}

impl Client {
    /// `base` is the service's root URL, e.g. `http://127.0.0.1:8080`.
    pub async fn connect(transport: Transport, base: &str) -> Result<Self, ClientError> {
        let base = base.trim_end_matches('/').to_string();
        Ok(match transport {
            Transport::Http => Self::Http {
                client: reqwest::Client::builder()
                    .pool_max_idle_per_host(64)
                    .build()?,
                base,
            },
            Transport::Grpc => Self::Grpc {
                client: NavigatorClient::connect(base)
                    .await
                    .map_err(|e| ClientError::Transport(e.to_string()))?
                    .max_decoding_message_size(64 << 20),
            },
        })
    }

    pub async fn create_session(
        &self,
        req: &CreateSessionRequest,
    ) -> Result<SessionInfo, ClientError> {
        match self {
            Self::Http { client, base } => {
                let resp = client
                    .post(format!("{base}/v1/sessions"))
                    .json(req)
                    .send()
                    .await?;
                if !resp.status().is_success() {
                    return Err(problem_of(resp).await);
                }
                Ok(resp.json().await?)
            }
            Self::Grpc { client } => {
                let s = client
                    .clone()
                    .create_session(create_request_to_pb(req))
                    .await
                    .map_err(from_status)?;
                Ok(session_from_pb(s.into_inner())?)
            }
        }
    }

    pub async fn session(&self, id: &str) -> Result<SessionInfo, ClientError> {
        match self {
            Self::Http { client, base } => {
                let resp = client
                    .get(format!("{base}/v1/sessions/{id}"))
                    .send()
                    .await?;
                if !resp.status().is_success() {
                    return Err(problem_of(resp).await);
                }
                Ok(resp.json().await?)
            }
            Self::Grpc { client } => {
                let s = client
                    .clone()
                    .get_session(pb::GetSessionRequest {
                        session_id: id.to_string(),
                    })
                    .await
                    .map_err(from_status)?;
                Ok(session_from_pb(s.into_inner())?)
            }
        }
    }

    pub async fn delete_session(&self, id: &str) -> Result<(), ClientError> {
        match self {
            Self::Http { client, base } => {
                let resp = client
                    .delete(format!("{base}/v1/sessions/{id}"))
                    .send()
                    .await?;
                if !resp.status().is_success() {
                    return Err(problem_of(resp).await);
                }
                Ok(())
            }
            Self::Grpc { client } => {
                client
                    .clone()
                    .delete_session(pb::DeleteSessionRequest {
                        session_id: id.to_string(),
                    })
                    .await
                    .map_err(from_status)?;
                Ok(())
            }
        }
    }

    /// The session's top-down map (`GET /v1/sessions/{id}/map.png` or `GetMap`), PNG bytes.
    pub async fn map_png(&self, id: &str) -> Result<Vec<u8>, ClientError> {
        match self {
            Self::Http { client, base } => {
                let resp = client
                    .get(format!("{base}/v1/sessions/{id}/map.png"))
                    .send()
                    .await?;
                if !resp.status().is_success() {
                    return Err(problem_of(resp).await);
                }
                Ok(resp.bytes().await?.to_vec())
            }
            Self::Grpc { client } => Ok(client
                .clone()
                .get_map(pb::GetMapRequest {
                    session_id: id.to_string(),
                    step: None,
                })
                .await
                .map_err(from_status)?
                .into_inner()
                .data),
        }
    }

    pub async fn graph(&self, id: &str) -> Result<SceneGraph, ClientError> {
        match self {
            Self::Http { client, base } => {
                let resp = client
                    .get(format!("{base}/v1/sessions/{id}/graph"))
                    .send()
                    .await?;
                if !resp.status().is_success() {
                    return Err(problem_of(resp).await);
                }
                Ok(resp.json().await?)
            }
            Self::Grpc { client } => {
                let g = client
                    .clone()
                    .get_graph(pb::GetGraphRequest {
                        session_id: id.to_string(),
                        version: None,
                    })
                    .await
                    .map_err(from_status)?;
                Ok(graph_from_pb(g.into_inner())?)
            }
        }
    }

    /// A per-session frame channel: plain requests over HTTP, the `Navigate` stream over
    /// gRPC (frames answered in order).
    pub async fn channel(&self, id: &str) -> Result<FrameChannel, ClientError> {
        match self {
            Self::Http { client, base } => Ok(FrameChannel::Http {
                client: client.clone(),
                url: format!("{base}/v1/sessions/{id}/frames"),
            }),
            Self::Grpc { client } => {
                let (tx, rx) = mpsc::channel::<pb::NavigateRequest>(2);
                let stream = client
                    .clone()
                    .navigate(tokio_stream::wrappers::ReceiverStream::new(rx))
                    .await
                    .map_err(from_status)?
                    .into_inner();
                Ok(FrameChannel::Grpc {
                    id: id.to_string(),
                    tx,
                    rx: stream,
                })
            }
        }
    }
}

pub enum FrameChannel {
    Http {
        client: reqwest::Client,
        url: String,
    },
    Grpc {
        id: String,
        tx: mpsc::Sender<pb::NavigateRequest>,
        rx: tonic::Streaming<pb::NavigateResponse>,
    },
}

impl FrameChannel {
    pub async fn submit(&mut self, f: &OutgoingFrame) -> Result<Decision, ClientError> {
        match self {
            Self::Http { client, url } => {
                let resp = client.post(url.as_str()).json(&f.to_json()).send().await?;
                if !resp.status().is_success() {
                    return Err(problem_of(resp).await);
                }
                Ok(resp.json().await?)
            }
            Self::Grpc { id, tx, rx } => {
                tx.send(pb::NavigateRequest {
                    session_id: id.clone(),
                    frame: Some(f.to_pb()),
                })
                .await
                .map_err(|_| ClientError::Transport("navigate stream closed".into()))?;
                let resp = rx
                    .message()
                    .await
                    .map_err(from_status)?
                    .ok_or_else(|| ClientError::Transport("navigate stream ended".into()))?;
                match resp.result {
                    Some(pb::navigate_response::Result::Decision(d)) => {
                        Ok(convert::decision_from_pb(d)?)
                    }
                    Some(pb::navigate_response::Result::Problem(p)) => {
                        Err(ClientError::Problem(problem_from_pb(p)))
                    }
                    None => Err(ClientError::Decode(format!(
                        "frame {}: empty response",
                        resp.seq
                    ))),
                }
            }
        }
    }
}
