//! The simulator's robot side of the public API, over HTTP or gRPC. It uses nothing but
//! the documented contract, exactly as a robot would.

use crate::api::pb;
use crate::api::pb::navigator_client::NavigatorClient;
use crate::navigation::Decision;
use base64::Engine;
use serde::{Deserialize, Serialize};
use serde_json::json;
use tokio::sync::mpsc;
use tonic::transport::Channel;

#[derive(
    Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize, clap::ValueEnum,
)]
#[serde(rename_all = "lowercase")]
pub enum Transport {
    Http,
    Grpc,
}

/// One detection as the simulator's detector reports it.
#[derive(Debug, Clone)]
pub struct DetectionPayload {
    pub label: String,
    pub score: f64,
    pub bbox: [f64; 4],
    pub rle_counts: Vec<u32>,
}

/// One frame, already rendered.
#[derive(Debug, Clone)]
pub struct FramePayload {
    pub seq: u64,
    pub position: [f64; 3],
    pub orientation_xyzw: [f64; 4],
    pub width: u32,
    pub height: u32,
    /// Raw little-endian f32 metres (`f32_m`).
    pub depth_f32_le: Vec<u8>,
    pub detections: Vec<DetectionPayload>,
}

/// A candidate the service gave up on, as the decision reported it.
#[derive(Debug, Clone, PartialEq)]
pub struct Rejection {
    pub label: String,
    pub position: [f64; 2],
    pub reason: String,
}

/// The parts of a decision the simulator acts on and reports.
#[derive(Debug, Clone, PartialEq)]
pub struct Answer {
    pub action: String,
    pub mode: String,
    pub target_kind: String,
    /// World `[x, y]` of the target, when it has one.
    pub target_position: Option<[f64; 2]>,
    pub summary: String,
    pub rejections: Vec<Rejection>,
    /// The service's own per-stage times for this frame, milliseconds.
    pub map_ms: f64,
    pub plan_ms: f64,
    pub total_ms: f64,
}

#[derive(Clone)]
pub enum NavClient {
    Http {
        client: reqwest::Client,
        base: String,
    },
    Grpc {
        client: NavigatorClient<Channel>,
    },
}

pub struct SessionParams<'a> {
    pub goal: &'a str,
    pub width: u32,
    pub height: u32,
    pub hfov_deg: f64,
    pub policy: &'a str,
    pub seed: u64,
    pub max_steps: u32,
    pub success_distance_m: f64,
    /// `embedded` or `llm`.
    pub reasoner: &'a str,
    pub sync_llm: bool,
}

/// What a session reports of its reasoner traffic (`SessionInfo.reasoning`).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct ReasonerTraffic {
    pub llm_calls: u64,
    pub llm_questions: u64,
    pub llm_fallbacks: u64,
    #[serde(default)]
    pub llm_stand_in_scores: u64,
    pub uncached_protocol_requests: u64,
}

impl NavClient {
    pub async fn connect(transport: Transport, base: &str) -> anyhow::Result<Self> {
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
                    .await?
                    .max_decoding_message_size(64 << 20),
            },
        })
    }

    pub async fn create_session(&self, p: &SessionParams<'_>) -> anyhow::Result<String> {
        match self {
            Self::Http { client, base } => {
                let body = json!({
                    "goal": p.goal,
                    "camera": {"width": p.width, "height": p.height, "hfov_deg": p.hfov_deg},
                    "options": {"policy": p.policy, "seed": p.seed, "max_steps": p.max_steps,
                                "success_distance_m": p.success_distance_m,
                                "reasoner": p.reasoner, "sync_llm": p.sync_llm},
                });
                let resp = client
                    .post(format!("{base}/v1/sessions"))
                    .json(&body)
                    .send()
                    .await?;
                let status = resp.status();
                let v: serde_json::Value = resp.json().await?;
                if !status.is_success() {
                    anyhow::bail!(
                        "create session: {status}: {}",
                        v["detail"].as_str().unwrap_or("")
                    );
                }
                v["session_id"]
                    .as_str()
                    .map(str::to_string)
                    .ok_or_else(|| anyhow::anyhow!("create session: no session_id"))
            }
            Self::Grpc { client } => {
                let req = pb::CreateSessionRequest {
                    goal: p.goal.to_string(),
                    camera: Some(pb::Camera {
                        width: p.width,
                        height: p.height,
                        hfov_deg: Some(p.hfov_deg),
                        ..Default::default()
                    }),
                    agent: None,
                    options: Some(pb::SessionOptions {
                        policy: Some(p.policy.to_string()),
                        reasoner: Some(p.reasoner.to_string()),
                        seed: Some(p.seed),
                        max_steps: Some(p.max_steps),
                        success_distance_m: Some(p.success_distance_m),
                        sync_llm: Some(p.sync_llm),
                    }),
                };
                let s = client.clone().create_session(req).await.map_err(|s| {
                    anyhow::anyhow!("create session: {}: {}", s.code(), s.message())
                })?;
                Ok(s.into_inner().session_id)
            }
        }
    }

    /// The session's reasoner traffic; `None` over gRPC, whose `Session` carries only the
    /// LLM call count.
    pub async fn reasoner_traffic(&self, id: &str) -> anyhow::Result<Option<ReasonerTraffic>> {
        match self {
            Self::Http { client, base } => {
                let v: serde_json::Value = client
                    .get(format!("{base}/v1/sessions/{id}"))
                    .send()
                    .await?
                    .error_for_status()?
                    .json()
                    .await?;
                Ok(Some(serde_json::from_value(v["reasoning"].clone())?))
            }
            Self::Grpc { .. } => Ok(None),
        }
    }

    pub async fn delete_session(&self, id: &str) {
        // Best effort: an idle session would also be closed by the server's timeout.
        match self {
            Self::Http { client, base } => {
                let _ = client
                    .delete(format!("{base}/v1/sessions/{id}"))
                    .send()
                    .await;
            }
            Self::Grpc { client } => {
                let _ = client
                    .clone()
                    .delete_session(pb::DeleteSessionRequest {
                        session_id: id.to_string(),
                    })
                    .await;
            }
        }
    }

    /// The session's top-down map (`GET /v1/sessions/{id}/map.png` or `GetMap`).
    pub async fn map_png(&self, id: &str) -> anyhow::Result<Vec<u8>> {
        match self {
            Self::Http { client, base } => {
                let resp = client
                    .get(format!("{base}/v1/sessions/{id}/map.png"))
                    .send()
                    .await?;
                if !resp.status().is_success() {
                    anyhow::bail!("map: {}", resp.status());
                }
                Ok(resp.bytes().await?.to_vec())
            }
            Self::Grpc { client } => Ok(client
                .clone()
                .get_map(pb::GetMapRequest {
                    session_id: id.to_string(),
                })
                .await
                .map_err(|s| anyhow::anyhow!("map: {}: {}", s.code(), s.message()))?
                .into_inner()
                .data),
        }
    }

    /// The session's scene graph nodes as `(kind, label, position)`.
    pub async fn graph_nodes(&self, id: &str) -> anyhow::Result<Vec<(String, String, [f64; 3])>> {
        match self {
            Self::Http { client, base } => {
                let resp = client
                    .get(format!("{base}/v1/sessions/{id}/graph"))
                    .send()
                    .await?;
                if !resp.status().is_success() {
                    anyhow::bail!("graph: {}", resp.status());
                }
                let g: crate::graph::SceneGraph = resp.json().await?;
                Ok(g.nodes
                    .into_iter()
                    .map(|n| {
                        let kind = serde_json::to_value(n.kind)
                            .ok()
                            .and_then(|v| v.as_str().map(str::to_string))
                            .unwrap_or_default();
                        (kind, n.label, n.position)
                    })
                    .collect())
            }
            Self::Grpc { client } => {
                let g = client
                    .clone()
                    .get_graph(pb::GetGraphRequest {
                        session_id: id.to_string(),
                    })
                    .await
                    .map_err(|s| anyhow::anyhow!("graph: {}: {}", s.code(), s.message()))?
                    .into_inner();
                Ok(g.nodes
                    .into_iter()
                    .map(|n| {
                        let p = n.position.unwrap_or_default();
                        (n.kind, n.label, [p.x, p.y, p.z])
                    })
                    .collect())
            }
        }
    }

    /// A per-episode channel: plain requests over HTTP, the `Navigate` stream over gRPC.
    pub async fn channel(&self, id: &str) -> anyhow::Result<EpisodeChannel> {
        match self {
            Self::Http { client, base } => Ok(EpisodeChannel::Http {
                client: client.clone(),
                url: format!("{base}/v1/sessions/{id}/frames"),
            }),
            Self::Grpc { client } => {
                let (tx, rx) = mpsc::channel::<pb::NavigateRequest>(2);
                let stream = client
                    .clone()
                    .navigate(tokio_stream::wrappers::ReceiverStream::new(rx))
                    .await
                    .map_err(|s| anyhow::anyhow!("navigate: {}: {}", s.code(), s.message()))?
                    .into_inner();
                Ok(EpisodeChannel::Grpc {
                    id: id.to_string(),
                    tx,
                    rx: stream,
                })
            }
        }
    }
}

pub enum EpisodeChannel {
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

impl EpisodeChannel {
    pub async fn submit(&mut self, f: FramePayload) -> anyhow::Result<Answer> {
        match self {
            Self::Http { client, url } => {
                let detections: Vec<serde_json::Value> = f
                    .detections
                    .iter()
                    .map(|d| {
                        json!({"label": d.label, "score": d.score, "bbox": d.bbox,
                               "mask": {"size": [f.height, f.width], "counts": d.rle_counts}})
                    })
                    .collect();
                let body = json!({
                    "seq": f.seq,
                    "timestamp_s": f.seq as f64 * 0.1,
                    "pose": {"position": f.position, "orientation": f.orientation_xyzw},
                    "depth": {"encoding": "f32_m",
                              "data": base64::engine::general_purpose::STANDARD.encode(&f.depth_f32_le)},
                    "detections": detections,
                });
                let resp = client.post(url.as_str()).json(&body).send().await?;
                let status = resp.status();
                if !status.is_success() {
                    let text = resp.text().await.unwrap_or_default();
                    anyhow::bail!("frame {}: {status}: {text}", f.seq);
                }
                let d: Decision = resp.json().await?;
                Ok(Answer {
                    action: d.action.as_str().to_string(),
                    mode: d.mode.as_str().to_string(),
                    target_kind: d.target.kind.as_str().to_string(),
                    target_position: d.target.position,
                    summary: d.explanation.summary,
                    rejections: d
                        .goal_rejections
                        .into_iter()
                        .map(|r| Rejection {
                            label: r.label,
                            position: r.position,
                            reason: r.reason,
                        })
                        .collect(),
                    map_ms: d.timings_ms.map,
                    plan_ms: d.timings_ms.plan,
                    total_ms: d.timings_ms.total,
                })
            }
            Self::Grpc { id, tx, rx } => {
                let frame = pb::Frame {
                    seq: f.seq,
                    timestamp_s: f.seq as f64 * 0.1,
                    pose: Some(pb::Pose {
                        position: f.position.to_vec(),
                        orientation: f.orientation_xyzw.to_vec(),
                    }),
                    depth: Some(pb::Image {
                        encoding: "f32_m".to_string(),
                        data: f.depth_f32_le,
                    }),
                    rgb: None,
                    detections: f
                        .detections
                        .into_iter()
                        .map(|d| pb::Detection {
                            label: d.label,
                            score: d.score,
                            bbox: d.bbox.to_vec(),
                            mask: Some(pb::Mask {
                                size: vec![f.height, f.width],
                                counts: d.rle_counts,
                            }),
                        })
                        .collect(),
                };
                tx.send(pb::NavigateRequest {
                    session_id: id.clone(),
                    frame: Some(frame),
                })
                .await
                .map_err(|_| anyhow::anyhow!("navigate stream closed"))?;
                let resp = rx
                    .message()
                    .await
                    .map_err(|s| anyhow::anyhow!("navigate: {}: {}", s.code(), s.message()))?
                    .ok_or_else(|| anyhow::anyhow!("navigate stream ended"))?;
                match resp.result {
                    Some(pb::navigate_response::Result::Decision(d)) => {
                        let t = d.timings_ms.unwrap_or_default();
                        let target = d.target.unwrap_or_default();
                        Ok(Answer {
                            action: d.action,
                            mode: d.mode,
                            target_kind: target.kind,
                            target_position: target.position.map(|p| [p.x, p.y]),
                            summary: d.explanation.map(|e| e.summary).unwrap_or_default(),
                            rejections: d
                                .goal_rejections
                                .into_iter()
                                .map(|r| {
                                    let p = r.position.unwrap_or_default();
                                    Rejection {
                                        label: r.label,
                                        position: [p.x, p.y],
                                        reason: r.reason,
                                    }
                                })
                                .collect(),
                            map_ms: t.map,
                            plan_ms: t.plan,
                            total_ms: t.total,
                        })
                    }
                    Some(pb::navigate_response::Result::Problem(p)) => {
                        anyhow::bail!(
                            "frame {}: {} {}: {}",
                            resp.seq,
                            p.status,
                            p.r#type,
                            p.detail
                        )
                    }
                    None => anyhow::bail!("frame {}: empty response", resp.seq),
                }
            }
        }
    }
}
