//! The simulator's robot side of the public API, over HTTP or gRPC: a thin layer on
//! `sgnav_client` that reduces decisions to what the simulator acts on and reports. It uses
//! nothing but the documented contract, exactly as a robot would.

use serde::{Deserialize, Serialize};
use sgnav_client::codec::Rle;
use sgnav_client::wire::{
    CameraRequest, CreateSessionRequest, Decision, OptionsRequest, SceneGraph,
};
use sgnav_client::{
    Client, ClientError, EncodedImage, FrameChannel, OutgoingDetection, OutgoingFrame,
};

/// Which transport the simulated robots use (`--transport`).
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize, clap::ValueEnum,
)]
#[serde(rename_all = "lowercase")]
pub enum Transport {
    Http,
    Grpc,
}

impl From<Transport> for sgnav_client::Transport {
    fn from(t: Transport) -> Self {
        match t {
            Transport::Http => Self::Http,
            Transport::Grpc => Self::Grpc,
        }
    }
}

/// One detection as the simulator's detector reports it.
#[derive(Debug, Clone)]
pub struct DetectionPayload {
    pub label: String,
    pub score: f64,
    pub bbox: [f64; 4],
    pub mask: Rle,
}

/// One frame, already rendered.
#[derive(Debug, Clone)]
pub struct FramePayload {
    pub seq: u64,
    pub position: [f64; 3],
    pub orientation_xyzw: [f64; 4],
    /// Raw little-endian f32 metres (`f32_m`).
    pub depth_f32_le: Vec<u8>,
    pub detections: Vec<DetectionPayload>,
}

impl FramePayload {
    fn outgoing(self) -> OutgoingFrame {
        OutgoingFrame {
            seq: self.seq,
            timestamp_s: self.seq as f64 * 0.1,
            position: self.position,
            orientation_xyzw: self.orientation_xyzw,
            depth: EncodedImage {
                encoding: "f32_m".to_string(),
                data: self.depth_f32_le,
            },
            rgb: None,
            detections: self
                .detections
                .into_iter()
                .map(|d| OutgoingDetection {
                    label: d.label,
                    score: d.score,
                    bbox: Some(d.bbox),
                    mask: Some(d.mask),
                })
                .collect(),
        }
    }
}

/// A candidate the service gave up on, as the decision reported it.
#[derive(Debug, Clone, PartialEq)]
pub struct Rejection {
    pub label: String,
    pub position: [f64; 2],
    pub reason: String,
    /// `verification` or `unreachable`, as the service reports it.
    pub cause: String,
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

impl From<Decision> for Answer {
    fn from(d: Decision) -> Self {
        Self {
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
                    cause: r.cause,
                })
                .collect(),
            map_ms: d.timings_ms.map,
            plan_ms: d.timings_ms.plan,
            total_ms: d.timings_ms.total,
        }
    }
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
    /// Questions the pool answered from its caches.
    #[serde(default)]
    pub llm_cache_hits: u64,
    pub llm_fallbacks: u64,
    #[serde(default)]
    pub llm_stand_in_scores: u64,
    pub uncached_protocol_requests: u64,
}

#[derive(Clone)]
pub struct NavClient {
    client: Client,
}

impl NavClient {
    pub async fn connect(transport: Transport, base: &str) -> Result<Self, ClientError> {
        Ok(Self {
            client: Client::connect(transport.into(), base).await?,
        })
    }

    pub async fn create_session(&self, p: &SessionParams<'_>) -> Result<String, ClientError> {
        let req = CreateSessionRequest {
            goal: p.goal.to_string(),
            camera: CameraRequest {
                width: p.width,
                height: p.height,
                hfov_deg: Some(p.hfov_deg),
                ..Default::default()
            },
            agent: None,
            options: Some(OptionsRequest {
                policy: Some(p.policy.to_string()),
                reasoner: Some(p.reasoner.to_string()),
                seed: Some(p.seed),
                max_steps: Some(p.max_steps),
                success_distance_m: Some(p.success_distance_m),
                sync_llm: Some(p.sync_llm),
            }),
        };
        Ok(self.client.create_session(&req).await?.session_id)
    }

    /// The session's reasoner traffic.
    pub async fn reasoner_traffic(&self, id: &str) -> Result<ReasonerTraffic, ClientError> {
        let r = self.client.session(id).await?.reasoning;
        Ok(ReasonerTraffic {
            llm_calls: r.llm_calls,
            llm_questions: r.llm_questions,
            llm_cache_hits: r.llm_cache_hits,
            llm_fallbacks: r.llm_fallbacks,
            llm_stand_in_scores: r.llm_stand_in_scores,
            uncached_protocol_requests: r.uncached_protocol_requests,
        })
    }

    /// Best effort: an idle session would also be closed by the server's timeout.
    pub async fn delete_session(&self, id: &str) {
        let _ = self.client.delete_session(id).await;
    }

    pub async fn map_png(&self, id: &str) -> Result<Vec<u8>, ClientError> {
        self.client.map_png(id).await
    }

    /// The session's scene graph, as the contract serves it.
    pub async fn graph(&self, id: &str) -> Result<SceneGraph, ClientError> {
        self.client.graph(id).await
    }

    pub async fn channel(&self, id: &str) -> Result<EpisodeChannel, ClientError> {
        Ok(EpisodeChannel {
            inner: self.client.channel(id).await?,
        })
    }
}

/// A per-episode channel: plain requests over HTTP, the `Navigate` stream over gRPC.
pub struct EpisodeChannel {
    inner: FrameChannel,
}

impl EpisodeChannel {
    pub async fn submit(&mut self, f: FramePayload) -> Result<Answer, ClientError> {
        Ok(self.inner.submit(&f.outgoing()).await?.into())
    }
}
