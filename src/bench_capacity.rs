//! `sgnav bench --sessions 50,100,200,400 --rate-hz 2`: the fixed-rate capacity curve, the
//! sizing number a fleet operator asks for (how many robots at 2 Hz one node holds within a
//! latency budget).
//!
//! Open loop: every session sends a 640×480 `png16_mm` frame with 10 detections on its own
//! clock, whether or not the previous one has been answered, so an overloaded server shows
//! up as latency and errors instead of as a slower client (a closed loop would hide it).
//! Latency runs from the frame's scheduled send time to its answer, so a client that falls
//! behind its clock cannot hide queueing either.
//!
//! The server runs as a separate process (`sgnav serve` on a loopback port, no store), so
//! the load generator, this process, does not share its runtime; both processes' CPU use is
//! read from `/proc` and printed, because on a small machine they still share the cores.
//! Over HTTP each frame is one POST; over gRPC each session holds one `Navigate` stream,
//! which the server answers in order, one frame at a time.

use crate::bench::{HEIGHT, WIDTH, bench_request, frame_body_tails, synthetic_frames};
use crate::bench_storage::create_sessions;
use futures::StreamExt;
use sgnav_client::pb;
use sgnav_core::geom::Intrinsics;
use std::sync::Arc;
use std::time::{Duration, Instant};
use tokio::sync::Mutex;

/// The latency budget the curve is read against (issue 15).
const P99_BUDGET_MS: f64 = 50.0;
/// Sessions per gRPC connection: below the server's default limit on concurrent HTTP/2
/// streams per connection, so no stream waits for a slot.
const STREAMS_PER_CONNECTION: usize = 50;

#[derive(Debug, Clone, clap::Args)]
pub struct CapacityArgs {
    /// Run only the fixed-rate capacity curve, at these session counts (comma-separated).
    #[arg(long, value_delimiter = ',')]
    pub sessions: Vec<usize>,
    /// Frames per second each session sends in the capacity curve.
    #[arg(long, default_value_t = 2.0)]
    pub rate_hz: f64,
    /// Seconds measured at each point of the curve (after a warm-up of a few frames).
    #[arg(long, default_value_t = 20.0)]
    pub capacity_seconds: f64,
    /// Transports of the curve: `http`, `grpc` or both.
    #[arg(long, value_delimiter = ',', default_value = "http,grpc")]
    pub capacity_transports: Vec<String>,
    /// Navigation policy of the curve's sessions.
    #[arg(long, default_value = "sgnav")]
    pub capacity_policy: String,
    /// Seconds over which the sessions of a point start, evenly: robots of a fleet are at
    /// different points of their episodes, and sessions started together would reach their
    /// costly frames (the first reasoning over a fresh graph) together.
    #[arg(long, default_value_t = 10.0)]
    pub capacity_ramp_s: f64,
}

/// What one point of the curve measured.
#[derive(Default)]
struct Point {
    latencies_ms: Vec<f64>,
    ok: u64,
    busy: u64,
    conflict: u64,
    other: u64,
}

impl Point {
    fn record(&mut self, status: Outcome, ms: f64) {
        match status {
            Outcome::Ok => {
                self.ok += 1;
                self.latencies_ms.push(ms);
            }
            Outcome::Busy => self.busy += 1,
            Outcome::Conflict => self.conflict += 1,
            Outcome::Other => self.other += 1,
        }
    }

    fn errors(&self) -> u64 {
        self.busy + self.conflict + self.other
    }
}

#[derive(Debug, Clone, Copy)]
enum Outcome {
    Ok,
    /// 429 / RESOURCE_EXHAUSTED: the session's mailbox was full.
    Busy,
    /// 409: a frame overtaken by a later one of the same session (HTTP only).
    Conflict,
    Other,
}

fn quantile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let i = ((sorted.len() as f64 - 1.0) * q).round() as usize;
    sorted.get(i).copied().unwrap_or(f64::NAN)
}

/// CPU time (user + system) a process has used, in seconds, from `/proc/<pid>/stat`.
#[cfg(target_os = "linux")]
fn cpu_seconds(pid: Option<u32>) -> Option<f64> {
    let path = match pid {
        Some(p) => format!("/proc/{p}/stat"),
        None => "/proc/self/stat".to_string(),
    };
    let text = std::fs::read_to_string(path).ok()?;
    // Fields after the command name (which may hold spaces) start after the last ')'.
    let rest = text.rsplit_once(')')?.1;
    let fields: Vec<&str> = rest.split_whitespace().collect();
    // utime and stime are fields 14 and 15 of the line, 12 and 13 after the name.
    let utime: f64 = fields.get(11)?.parse().ok()?;
    let stime: f64 = fields.get(12)?.parse().ok()?;
    let ticks = rustix::param::clock_ticks_per_second() as f64;
    Some((utime + stime) / ticks)
}

#[cfg(not(target_os = "linux"))]
fn cpu_seconds(_pid: Option<u32>) -> Option<f64> {
    None
}

/// The `sgnav` binary to serve with: this one, or the `sgnav` beside `sgnav-bench`.
fn server_binary() -> anyhow::Result<std::path::PathBuf> {
    let me = std::env::current_exe()?;
    if me.file_stem().is_some_and(|s| s == "sgnav") {
        return Ok(me);
    }
    let sibling = me.with_file_name(format!("sgnav{}", std::env::consts::EXE_SUFFIX));
    if sibling.exists() {
        Ok(sibling)
    } else {
        anyhow::bail!(
            "the capacity curve serves with the `sgnav` binary, not found at {}",
            sibling.display()
        )
    }
}

/// `sgnav serve` in its own process on a free loopback port; killed when dropped.
struct ChildServer {
    child: std::process::Child,
    base: String,
}

impl Drop for ChildServer {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

impl ChildServer {
    async fn start(max_sessions: usize) -> anyhow::Result<Self> {
        let port = std::net::TcpListener::bind("127.0.0.1:0")?
            .local_addr()?
            .port();
        let listen = format!("127.0.0.1:{port}");
        let child = std::process::Command::new(server_binary()?)
            .args(["serve", "--listen", &listen])
            .env("SGNAV__STORAGE__URL", "none")
            .env("SGNAV__SESSION__MAX_SESSIONS", max_sessions.to_string())
            .env("RUST_LOG", "warn")
            .stdout(std::process::Stdio::null())
            .spawn()?;
        let server = Self {
            child,
            base: format!("http://{listen}"),
        };
        let base = server.base.clone();
        let client = reqwest::Client::new();
        let deadline = Instant::now() + Duration::from_secs(30);
        loop {
            if let Ok(r) = client.get(format!("{base}/readyz")).send().await
                && r.status().is_success()
            {
                break;
            }
            if Instant::now() > deadline {
                anyhow::bail!("sgnav serve on {listen} was not ready within 30 s");
            }
            tokio::time::sleep(Duration::from_millis(100)).await;
        }
        Ok(server)
    }

    fn pid(&self) -> Option<u32> {
        Some(self.child.id())
    }
}

pub async fn run(args: &CapacityArgs) -> anyhow::Result<()> {
    let max = args.sessions.iter().copied().max().unwrap_or(0);
    if max == 0 || !(args.rate_hz.is_finite() && args.rate_hz > 0.0) {
        anyhow::bail!("--sessions needs positive counts and --rate-hz a positive rate");
    }
    // Room for every point's sessions at once: a deleted session's place is freed when its
    // actor has finished, which may be after the next point has started creating.
    let all: usize = args.sessions.iter().sum();
    let server = ChildServer::start(all + 8).await?;
    let k = Intrinsics::from_hfov(WIDTH, HEIGHT, 79f32.to_radians());
    let frames = synthetic_frames(&k)?;
    let detections = serde_json::to_value(crate::bench::detection_json(WIDTH, HEIGHT))?;
    let tails = Arc::new(frame_body_tails(&frames, |_| detections.clone()));
    let pb_frames = Arc::new(crate::bench::pb_frames(&frames)?);
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    println!(
        "== capacity: open-loop sessions at {} Hz, {WIDTH}x{HEIGHT} png16_mm + 10 detections (the bench's 4x4 m room), policy {}; per point the sessions start evenly over {:.0} s, then {:.0} s are measured; server `sgnav serve` in its own process (no store, {cores} cores, default compute pool), this process generating load",
        args.rate_hz, args.capacity_policy, args.capacity_ramp_s, args.capacity_seconds
    );
    println!(
        "{:<5} {:>8} {:>9} {:>9} {:>8} {:>8} {:>8} {:>7} {:>6} {:>6} {:>10} {:>10}",
        "",
        "sessions",
        "offered/s",
        "answered/s",
        "p50 ms",
        "p99 ms",
        "p999 ms",
        "429",
        "409",
        "other",
        "server CPU",
        "loadgen CPU"
    );
    let mut best: Vec<(String, Option<usize>)> = Vec::new();
    for transport in &args.capacity_transports {
        let grpc = match transport.as_str() {
            "http" => false,
            "grpc" => true,
            other => anyhow::bail!("unknown transport {other:?} (http or grpc)"),
        };
        let mut largest = None;
        for &n in &args.sessions {
            let (point, wall_s, server_cpu, own_cpu) =
                measure(&server, args, n, grpc, &tails, &pb_frames).await?;
            let mut sorted = point.latencies_ms.clone();
            sorted.sort_by(f64::total_cmp);
            let p99 = quantile(&sorted, 0.99);
            let cpu = |c: Option<f64>| {
                c.map_or("n/a".to_string(), |s| format!("{:.2} cores", s / wall_s))
            };
            println!(
                "{:<5} {:>8} {:>9.1} {:>9.1} {:>8.1} {:>8.1} {:>8.1} {:>7} {:>6} {:>6} {:>10} {:>10}",
                transport,
                n,
                n as f64 * args.rate_hz,
                point.ok as f64 / wall_s,
                quantile(&sorted, 0.5),
                p99,
                quantile(&sorted, 0.999),
                point.busy,
                point.conflict,
                point.other,
                cpu(server_cpu),
                cpu(own_cpu)
            );
            if p99 <= P99_BUDGET_MS && point.errors() == 0 {
                largest = Some(largest.map_or(n, |m: usize| m.max(n)));
            }
        }
        best.push((transport.clone(), largest));
    }
    for (transport, largest) in best {
        match largest {
            Some(n) => println!(
                "largest session count at {} Hz with p99 <= {P99_BUDGET_MS} ms and no errors, {transport}: {n} (target >= 200: {})",
                args.rate_hz,
                if n >= 200 { "met" } else { "missed" }
            ),
            None => println!(
                "largest session count at {} Hz with p99 <= {P99_BUDGET_MS} ms and no errors, {transport}: none of those measured (target >= 200: missed)",
                args.rate_hz
            ),
        }
    }
    drop(server);
    Ok(())
}

/// One point: `n` sessions at the rate for the measured seconds, after a warm-up; returns
/// what was measured, its wall time and both processes' CPU seconds over it.
async fn measure(
    server: &ChildServer,
    args: &CapacityArgs,
    n: usize,
    grpc: bool,
    tails: &Arc<Vec<String>>,
    pb_frames: &Arc<Vec<pb::Frame>>,
) -> anyhow::Result<(Point, f64, Option<f64>, Option<f64>)> {
    let http = reqwest::Client::builder()
        .pool_max_idle_per_host(n.max(16))
        .build()?;
    let mut request = bench_request();
    if let Some(o) = request.options.as_mut() {
        o.policy = Some(args.capacity_policy.clone());
    }
    let ids = create_sessions(&http, &server.base, n, Some(&request)).await?;
    let period = Duration::from_secs_f64(1.0 / args.rate_hz);
    let ramp = Duration::from_secs_f64(args.capacity_ramp_s.max(0.0));
    let warmup = period * 4;
    let measured = Duration::from_secs_f64(args.capacity_seconds);
    let start = tokio::time::Instant::now() + Duration::from_millis(200);
    let measure_from = start + ramp + warmup;
    let end = measure_from + measured;
    let point = Arc::new(Mutex::new(Point::default()));
    let mut channels = Vec::new();
    if grpc {
        for _ in 0..n.div_ceil(STREAMS_PER_CONNECTION) {
            channels.push(
                tonic::transport::Endpoint::from_shared(server.base.clone())?
                    .connect()
                    .await?,
            );
        }
    }
    let mut tasks = Vec::new();
    for (i, id) in ids.iter().enumerate() {
        let offset = start_offset(i, n, period, ramp);
        let clock = Clock {
            first: start + offset,
            period,
            measure_from,
            end,
        };
        if grpc {
            let channel = channels
                .get(i / STREAMS_PER_CONNECTION)
                .cloned()
                .ok_or_else(|| anyhow::anyhow!("no gRPC connection"))?;
            tasks.push(tokio::spawn(grpc_robot(
                channel,
                id.clone(),
                pb_frames.clone(),
                clock,
                point.clone(),
            )));
        } else {
            tasks.push(tokio::spawn(http_robot(
                http.clone(),
                format!("{}/v1/sessions/{id}/frames", server.base),
                tails.clone(),
                clock,
                point.clone(),
            )));
        }
    }
    tokio::time::sleep_until(measure_from).await;
    let (server_cpu0, own_cpu0) = (cpu_seconds(server.pid()), cpu_seconds(None));
    let t0 = Instant::now();
    tokio::time::sleep_until(end).await;
    let wall_s = t0.elapsed().as_secs_f64();
    let (server_cpu1, own_cpu1) = (cpu_seconds(server.pid()), cpu_seconds(None));
    // Frames still in flight are answered within the robots' grace (and count, by their
    // scheduled time) or counted as errors.
    for t in tasks {
        t.await?;
    }
    for id in &ids {
        let _ = http
            .delete(format!("{}/v1/sessions/{id}", server.base))
            .send()
            .await;
    }
    let diff = |a: Option<f64>, b: Option<f64>| a.zip(b).map(|(a, b)| b - a);
    let point = std::mem::take(&mut *point.lock().await);
    Ok((
        point,
        wall_s,
        diff(server_cpu0, server_cpu1),
        diff(own_cpu0, own_cpu1),
    ))
}

/// When session `i` of `n` sends its first frame: its phase within the period is `i / n` of
/// it, so arrivals are spread evenly, and it starts a whole number of periods into the ramp,
/// drawn from the golden-ratio sequence so that the lag is independent of the phase.
fn start_offset(i: usize, n: usize, period: Duration, ramp: Duration) -> Duration {
    const GOLDEN: f64 = 0.618_033_988_749_895;
    let phase = period.mul_f64(i as f64 / n.max(1) as f64);
    let periods_in_ramp = (ramp.as_secs_f64() / period.as_secs_f64()).floor();
    let lag = ((i as f64 * GOLDEN).fract() * periods_in_ramp).floor();
    phase + period.mul_f64(lag)
}

/// One session's schedule: frames at `first + k × period` until `end`; only those
/// scheduled from `measure_from` on are recorded.
#[derive(Clone, Copy)]
struct Clock {
    first: tokio::time::Instant,
    period: Duration,
    measure_from: tokio::time::Instant,
    end: tokio::time::Instant,
}

/// One robot over HTTP: each frame its own request task, sent on the clock. Frames not
/// answered within two seconds of the end are cut off and counted as errors.
async fn http_robot(
    client: reqwest::Client,
    url: String,
    tails: Arc<Vec<String>>,
    clock: Clock,
    point: Arc<Mutex<Point>>,
) {
    let mut in_flight = Vec::new();
    let mut at = clock.first;
    let mut seq = 0u64;
    while at < clock.end {
        tokio::time::sleep_until(at).await;
        seq += 1;
        let body = format!(
            "{{\"seq\":{seq},{}",
            tails
                .get(seq as usize % tails.len().max(1))
                .map_or("", String::as_str)
        );
        let (client, url, point) = (client.clone(), url.clone(), point.clone());
        let recorded = at >= clock.measure_from;
        let scheduled = at.into_std();
        let task = tokio::spawn(async move {
            let res = client
                .post(url)
                .header("content-type", "application/json")
                .body(body)
                .send()
                .await;
            let outcome = match res {
                Ok(r) => {
                    let status = r.status().as_u16();
                    let _ = r.bytes().await;
                    match status {
                        200 => Outcome::Ok,
                        429 => Outcome::Busy,
                        409 => Outcome::Conflict,
                        _ => Outcome::Other,
                    }
                }
                Err(_) => Outcome::Other,
            };
            if recorded {
                let ms = scheduled.elapsed().as_secs_f64() * 1e3;
                point.lock().await.record(outcome, ms);
            }
        });
        in_flight.push((task, recorded));
        at += clock.period;
    }
    let grace = clock.end + Duration::from_secs(2);
    for (mut task, recorded) in in_flight {
        if tokio::time::timeout_at(grace, &mut task).await.is_err() {
            task.abort();
            if recorded {
                point.lock().await.other += 1;
            }
        }
    }
}

/// One robot over gRPC: one `Navigate` stream, frames pushed on the clock, answers read as
/// they come (in order).
async fn grpc_robot(
    channel: tonic::transport::Channel,
    id: String,
    frames: Arc<Vec<pb::Frame>>,
    clock: Clock,
    point: Arc<Mutex<Point>>,
) {
    let (tx, rx) = tokio::sync::mpsc::unbounded_channel::<pb::NavigateRequest>();
    let mut client = pb::navigator_client::NavigatorClient::new(channel);
    let stream = client
        .navigate(tokio_stream::wrappers::UnboundedReceiverStream::new(rx))
        .await;
    let mut inbound = match stream {
        Ok(r) => r.into_inner(),
        Err(_) => {
            point.lock().await.other += 1;
            return;
        }
    };
    let sent: Arc<Mutex<std::collections::VecDeque<(u64, Instant, bool)>>> = Arc::default();
    let sender = {
        let sent = sent.clone();
        tokio::spawn(async move {
            let mut at = clock.first;
            let mut seq = 0u64;
            while at < clock.end {
                tokio::time::sleep_until(at).await;
                seq += 1;
                let Some(frame) = frames.get(seq as usize % frames.len().max(1)) else {
                    break;
                };
                let mut frame = frame.clone();
                frame.seq = seq;
                sent.lock()
                    .await
                    .push_back((seq, at.into_std(), at >= clock.measure_from));
                if tx
                    .send(pb::NavigateRequest {
                        session_id: id.clone(),
                        frame: Some(frame),
                    })
                    .is_err()
                {
                    break;
                }
                at += clock.period;
            }
            // Dropping the sender ends the request stream once the answers are in.
        })
    };
    let grace = clock.end.into_std() + Duration::from_secs(2);
    loop {
        let remaining = grace.saturating_duration_since(Instant::now());
        let next = tokio::time::timeout(remaining, inbound.next()).await;
        let Ok(Some(message)) = next else { break };
        let Some((seq, scheduled, recorded)) = sent.lock().await.pop_front() else {
            break;
        };
        let outcome = match message {
            Ok(resp) if resp.seq == seq => match resp.result {
                Some(pb::navigate_response::Result::Decision(_)) => Outcome::Ok,
                Some(pb::navigate_response::Result::Problem(p)) if p.status == 429 => Outcome::Busy,
                _ => Outcome::Other,
            },
            _ => Outcome::Other,
        };
        if recorded {
            point
                .lock()
                .await
                .record(outcome, scheduled.elapsed().as_secs_f64() * 1e3);
        }
    }
    // Frames never answered within the grace count as errors.
    let unanswered = sent.lock().await.iter().filter(|(_, _, r)| *r).count() as u64;
    point.lock().await.other += unanswered;
    sender.abort();
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Arrivals are spread over the period whatever the ramp (a ramp of a whole number of
    /// periods per session once put every session in phase), and lags stay within it.
    #[test]
    fn sessions_start_spread_over_the_period_and_the_ramp() {
        let period = Duration::from_millis(500);
        for (n, ramp_s) in [(20usize, 10.0f64), (50, 10.0), (7, 0.0), (400, 10.0)] {
            let ramp = Duration::from_secs_f64(ramp_s);
            let mut phases_ms: Vec<u128> = (0..n)
                .map(|i| start_offset(i, n, period, ramp).as_micros() % period.as_micros())
                .collect();
            phases_ms.sort_unstable();
            phases_ms.dedup();
            assert_eq!(phases_ms.len(), n, "n={n}: two sessions share a phase");
            let latest = (0..n)
                .map(|i| start_offset(i, n, period, ramp))
                .max()
                .unwrap();
            assert!(latest <= ramp + period, "n={n}: {latest:?}");
            if ramp_s > 0.0 {
                let lags: std::collections::BTreeSet<u128> = (0..n)
                    .map(|i| start_offset(i, n, period, ramp).as_micros() / period.as_micros())
                    .collect();
                assert!(lags.len() >= (n.min(20)) / 2, "n={n}: lags {lags:?}");
            }
        }
    }
}
