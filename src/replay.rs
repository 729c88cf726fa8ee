//! `sgnav replay FILE | --session ID`: runs a recorded session again, offline, and reports
//! the first decision that differs from the recorded one, if any. A session with the
//! embedded reasoner goes through the same registry, actor and navigator the service uses
//! (in this process, with no store); a `reasoner: llm` session is answered from its
//! frames' reasoner tapes, as a restore answers it, and needs no LLM.
//! A difference means the build or the configuration changed how the session is decided;
//! timings are not compared, since no replay reproduces them.

use crate::config::{Config, ConfigError};
use crate::metrics::Metrics;
use crate::session::bag::{self, Bag, BagFrame, BagHeader};
use crate::session::{CreateSessionRequest, Creator, Registry};
use std::path::PathBuf;
use std::sync::Arc;

#[derive(Debug, Clone, clap::Args)]
pub struct ReplayArgs {
    /// A bag from `GET /v1/sessions/{id}/export`.
    #[arg(conflicts_with = "session", required_unless_present = "session")]
    pub file: Option<PathBuf>,
    /// A session in the store that `storage.url` names (the configuration's, or
    /// `--storage-url`).
    #[arg(long)]
    pub session: Option<String>,
    /// Overrides storage.url for `--session`.
    #[arg(long)]
    pub storage_url: Option<String>,
    /// The configuration the session is replayed under (defaults, then this file, then
    /// SGNAV__SECTION__KEY), as for `sgnav serve`.
    #[arg(long, env = "SGNAV_CONFIG")]
    pub config: Option<PathBuf>,
}

/// What a replay found.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ReplayReport {
    pub frames: usize,
    /// Decisions that differ from the recorded ones.
    pub differing: usize,
    /// The first that differs: its seq and a line naming the fields and both values.
    pub first: Option<(u64, String)>,
}

impl std::fmt::Display for ReplayReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match &self.first {
            None => write!(
                f,
                "replayed {} frames: every decision equals the recorded one (timings aside)",
                self.frames
            ),
            Some((seq, what)) => write!(
                f,
                "replayed {} frames: {} decisions differ; the first at seq {seq}: {what}",
                self.frames, self.differing
            ),
        }
    }
}

/// Why a session could not be replayed.
#[derive(Debug, thiserror::Error)]
pub enum ReplayError {
    #[error("{0}")]
    Config(#[from] ConfigError),
    #[error("reading the bag: {0}")]
    Bag(String),
    #[error("{0}")]
    Store(String),
    #[error(
        "frame seq {0} of this reasoner llm session has no reasoner tape, so its LLM answers are not known"
    )]
    NoTape(u64),
    #[error("the session cannot be replayed: {0}")]
    Session(String),
}

/// The bag of `--session ID`, read from the store.
async fn bag_from_store(cfg: &Config, id: &str) -> Result<Bag, ReplayError> {
    let store_err = |e: crate::storage::StorageError| ReplayError::Store(e.to_string());
    let storage = crate::storage::Storage::open(&cfg.storage, Default::default())
        .await
        .map_err(store_err)?
        .ok_or_else(|| ReplayError::Store("storage.url is \"none\": no store to read".into()))?;
    let stored = storage
        .session(id)
        .await
        .map_err(store_err)?
        .ok_or_else(|| ReplayError::Store(format!("session {id} is not in the store")))?;
    let frames = storage.all_frames(id).await.map_err(store_err)?;
    let header = BagHeader::new(&stored, frames.len() as u64).map_err(store_err)?;
    let frames = frames
        .iter()
        .map(BagFrame::new)
        .collect::<Result<Vec<_>, _>>()
        .map_err(store_err)?;
    Ok(Bag { header, frames })
}

/// The differing top-level fields of two decisions (timings aside), as one line.
fn difference(recorded: &serde_json::Value, replayed: &serde_json::Value) -> String {
    let empty = serde_json::Map::new();
    let a = recorded.as_object().unwrap_or(&empty);
    let b = replayed.as_object().unwrap_or(&empty);
    let mut keys: Vec<&String> = a.keys().chain(b.keys()).collect();
    keys.sort();
    keys.dedup();
    keys.into_iter()
        .filter(|k| k.as_str() != "timings_ms" && a.get(*k) != b.get(*k))
        .map(|k| {
            let show = |v: Option<&serde_json::Value>| {
                let text = v.map_or("(absent)".to_string(), |v| v.to_string());
                if text.len() > 160 {
                    format!("{}…", text.chars().take(160).collect::<String>())
                } else {
                    text
                }
            };
            format!(
                "{k}: recorded {}, replayed {}",
                show(a.get(k)),
                show(b.get(k))
            )
        })
        .collect::<Vec<_>>()
        .join("; ")
}

/// Replays `bag` under `cfg` (its store and LLM endpoints are not used).
pub async fn replay(bag: &Bag, cfg: &Config) -> Result<ReplayReport, ReplayError> {
    let request: CreateSessionRequest = serde_json::from_value(bag.header.request.clone())
        .map_err(|e| ReplayError::Bag(format!("the header's request: {e}")))?;
    let spec = crate::session::SessionSpec::resolve_for_replay(&request, cfg)
        .map_err(|e| ReplayError::Session(e.to_string()))?;
    if spec.options.reasoner == sgnav_core::navigation::Reasoner::Llm {
        return replay_taped(bag, cfg, &spec);
    }
    let mut offline = cfg.clone();
    offline.storage.url = "none".to_string();
    offline.llm.endpoints.clear();
    let registry = Registry::new(Arc::new(offline), Arc::new(Metrics::new()), None)
        .map_err(|e| ReplayError::Session(e.to_string()))?;
    let info = registry
        .create(&request, Creator::default())
        .await
        .map_err(|e| ReplayError::Session(e.to_string()))?;
    let mut report = ReplayReport::default();
    for f in &bag.frames {
        let raw = f.raw_frame().map_err(ReplayError::Bag)?;
        let replayed = registry
            .submit_frame(&info.session_id, raw)
            .await
            .map_err(|e| ReplayError::Session(format!("frame seq {}: {e}", f.seq)))?;
        compare(&mut report, f.seq, &f.decision.decision, &replayed, 0);
    }
    registry.close_all(std::time::Duration::from_secs(5)).await;
    Ok(report)
}

/// Notes a replayed decision against the recorded one (`misses`: reasoner calls that did
/// not match the frame's tape).
fn compare(
    report: &mut ReplayReport,
    seq: u64,
    recorded: &sgnav_client::wire::Decision,
    replayed: &sgnav_client::wire::Decision,
    misses: u64,
) {
    report.frames += 1;
    if misses == 0 && bag::same_decision(replayed, recorded) {
        return;
    }
    report.differing += 1;
    if report.first.is_none() {
        let to_json = |d: &sgnav_client::wire::Decision| {
            serde_json::to_value(d).unwrap_or(serde_json::Value::Null)
        };
        let mut what = difference(&to_json(recorded), &to_json(replayed));
        if misses > 0 {
            let tape = format!("{misses} reasoner calls did not match the frame's tape");
            what = if what.is_empty() {
                tape
            } else {
                format!("{tape}; {what}")
            };
        }
        report.first = Some((seq, what));
    }
}

/// A `reasoner: llm` session: its navigator, on this thread, takes each frame as a
/// restore does (`session::actor`'s taped step): the frame's recorded number of
/// reasoning passes, every reasoner call answered from the frame's tape (a call that
/// misses it is answered by the embedded reasoner and reported).
fn replay_taped(
    bag: &Bag,
    cfg: &Config,
    spec: &crate::session::SessionSpec,
) -> Result<ReplayReport, ReplayError> {
    use crate::session::tape::TapeReasoner;
    use sgnav_core::navigation::Navigator;
    use sgnav_core::reasoning::{EmbeddedReasoner, Reasoner};
    let session = ReplayError::Session;
    let embedded: Arc<dyn Reasoner> =
        Arc::new(EmbeddedReasoner::builtin().map_err(|e| session(e.to_string()))?);
    let tape = Arc::new(TapeReasoner::with_provenance(
        embedded,
        sgnav_core::graph::Provenance::Llm,
    ));
    let mut nav = Navigator::new(spec.nav_params(cfg), tape.clone()).map_err(session)?;
    let limits = sgnav_core::perception::Limits {
        max_detections: cfg.perception.max_detections,
        max_label_len: cfg.perception.max_label_len,
        min_detection_score: 0.0,
        max_image_pixels: cfg.perception.max_image_pixels,
    };
    let camera = spec.intrinsics();
    let mut report = ReplayReport::default();
    for f in &bag.frames {
        let raw = f.raw_frame().map_err(ReplayError::Bag)?;
        let frame = sgnav_core::perception::decode_frame(&raw, &camera, &limits)
            .map_err(|e| ReplayError::Bag(format!("frame seq {}: {e}", f.seq)))?;
        let taped = f.reasoner_tape.clone().ok_or(ReplayError::NoTape(f.seq))?;
        let reasons = taped.reasons;
        tape.replay(taped);
        let ingested = nav.ingest(&frame);
        for _ in 0..reasons {
            nav.reason();
        }
        let replayed = crate::contract::decision(nav.conclude(ingested));
        let misses = tape.record();
        compare(&mut report, f.seq, &f.decision.decision, &replayed, misses);
    }
    Ok(report)
}

/// `sgnav replay`: prints the report; `Ok(false)` when a decision differs.
pub async fn run(args: ReplayArgs) -> Result<bool, ReplayError> {
    let mut cfg = Config::load_unvalidated(args.config.as_deref())?;
    if let Some(url) = args.storage_url {
        cfg.storage.url = url;
    }
    cfg.validate()?;
    let bag = match (&args.file, &args.session) {
        (Some(path), _) => {
            let text = std::fs::read_to_string(path)
                .map_err(|e| ReplayError::Bag(format!("{}: {e}", path.display())))?;
            bag::parse(&text).map_err(ReplayError::Bag)?
        }
        (None, Some(id)) => bag_from_store(&cfg, id).await?,
        (None, None) => return Err(ReplayError::Bag("give a FILE or --session ID".into())),
    };
    if bag.frames.len() as u64 != bag.header.frames {
        return Err(ReplayError::Bag(format!(
            "the header counts {} frames but the bag holds {}: it was cut short",
            bag.header.frames,
            bag.frames.len()
        )));
    }
    let report = replay(&bag, &cfg).await?;
    println!(
        "session {} (goal {:?}): {report}",
        bag.header.session_id,
        bag.header
            .request
            .get("goal")
            .and_then(|g| g.as_str())
            .unwrap_or("?")
    );
    Ok(report.first.is_none())
}
