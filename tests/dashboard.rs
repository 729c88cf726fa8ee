//! The web dashboard: its assets' headers, and an end-to-end run in a real headless
//! Chromium (Debian's `/usr/bin/chromium`, driven by npm `playwright-core` from
//! `tests/dashboard/node_modules`; `scripts/test.sh` installs both) against the real server
//! while the synthetic room robot drives a session to the bed.
//!
//! The browser half is `tests/dashboard/e2e.mjs` (helpers in `lib.mjs`). They talk over
//! the script's stdin and stdout, one line each: the script says `READY` once the session
//! page is live, the test drives the rest of the run and answers `LAST {summary, step,
//! seq}`; the script checks the page, the node details, the timeline and the
//! accessibility scan, opens the fleet view and says `FLEET`; the test drives a second
//! session (sgnav, reasoning with the LLM: the server's one endpoint is the schema stub of
//! `common::llm_stub`) until the script says `PLOTTED` (the page has plotted that traffic,
//! the LLM pool's included), answers `DRIVEN`; the script checks an explanation marked on
//! that session's real graph, then the 300-node graph (a browser-side fixture for its
//! graph) and its frame time, then says `DELETE`; the test deletes the first session and
//! answers `DELETED`, and the script checks the closed banner, scrubs the closed session's
//! timeline (map, trajectory and graph of an earlier step), reopens it from its history,
//! and finally checks the fallback drawing used when the libraries are not bundled.
//! Screenshots (1280 and 400 px wide) land in `target/dashboard-screenshots/`.

// Test code: a failure should be loud, so unwrap, expect and panic are fine here.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

mod common;

use common::world::{Robot, Room};
use common::{TestServer, camera, create_session, frame_json, hang_guard, llm_stub, session_body};
use serde_json::{Value, json};
use std::path::{Path, PathBuf};
use std::process::Stdio;
use std::sync::{Arc, Mutex};
use tokio::io::{AsyncBufReadExt, AsyncWriteExt, BufReader};
use tokio::process::{Child, ChildStdin, Command};
use tokio::sync::mpsc;
use tokio::task::JoinHandle;

const CHROMIUM: &str = "/usr/bin/chromium";

fn manifest_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn assets_are_served_with_their_types_and_cache_headers() {
    let server = TestServer::start(|_| {}).await;
    let client = reqwest::Client::new();
    let js = "text/javascript; charset=utf-8";
    let css = "text/css; charset=utf-8";
    for (path, content_type) in [
        ("/", "text/html; charset=utf-8"),
        ("/assets/style.css", css),
        ("/assets/main.js", js),
        ("/assets/api.js", js),
        ("/assets/sessions.js", js),
        ("/assets/fleet.js", js),
        ("/assets/session/view.js", js),
        ("/assets/session/stream.js", js),
        ("/assets/session/timeline.js", js),
        ("/assets/session/map.js", js),
        ("/assets/session/graph.js", js),
        ("/assets/vendor/libs.js", js),
        ("/assets/vendor/libs.css", css),
    ] {
        let resp = client.get(server.url(path)).send().await.expect("get");
        assert_eq!(resp.status(), 200, "{path}");
        let h = resp.headers().clone();
        assert_eq!(h["content-type"], content_type, "{path}");
        assert_eq!(h["cache-control"], "no-cache", "{path}");
        assert_eq!(h["x-content-type-options"], "nosniff", "{path}");
        let etag = h["etag"].to_str().expect("etag").to_string();
        assert!(
            etag.starts_with('"') && etag.ends_with('"'),
            "{path}: {etag}"
        );
        let body = resp.text().await.expect("body");
        assert!(!body.is_empty(), "{path}");
        if path == "/" {
            assert!(body.contains(r#"<script type="module" src="/assets/main.js"></script>"#));
            assert!(body.contains("/assets/style.css") && body.contains("/assets/vendor/libs.css"));
            let csp = h["content-security-policy"].to_str().expect("csp");
            assert!(csp.contains("default-src 'none'"), "{csp}");
            assert!(csp.contains("script-src 'self';"), "{csp}");
            assert!(!csp.contains("unsafe"), "{csp}");
        }
        if path == "/assets/vendor/libs.js" {
            assert!(
                body.contains("available"),
                "libs.js says whether the libraries are there"
            );
        }
        let again = client
            .get(server.url(path))
            .header("if-none-match", &etag)
            .send()
            .await
            .expect("conditional get");
        assert_eq!(again.status(), 304, "{path} revalidates");
        assert_eq!(again.headers()["etag"].to_str().ok(), Some(etag.as_str()));
    }
    for path in [
        "/assets/nope.js",
        "/assets/session/nope.js",
        "/assets/vendor/nope.js",
    ] {
        let resp = client.get(server.url(path)).send().await.expect("get");
        assert_eq!(resp.status(), 404, "{path}");
        let p: Value = resp.json().await.expect("problem");
        assert_eq!(p["type"], "urn:sgnav:problem:route-not-found", "{path}");
    }
    server.stop().await.expect("clean stop");
}

/// What both halves said, for the failure message.
#[derive(Clone, Default)]
struct Transcript(Arc<Mutex<Vec<String>>>);

impl Transcript {
    fn push(&self, line: String) {
        if let Ok(mut v) = self.0.lock() {
            v.push(line);
        }
    }
    fn text(&self) -> String {
        self.0.lock().map(|v| v.join("\n")).unwrap_or_default()
    }
}

/// The browser script as a child process; killed if the test ends early. Its output is
/// read by two tasks that end when the script's pipes close, so once both have ended the
/// transcript holds everything the script printed.
struct Script {
    child: Child,
    stdin: Option<ChildStdin>,
    lines: mpsc::UnboundedReceiver<String>,
    readers: Vec<JoinHandle<()>>,
    log: Transcript,
}

impl Script {
    fn spawn(dir: &Path, base: &str, session: &str, shots: &Path, big: &str) -> Self {
        let shots = shots.display().to_string();
        Self::spawn_script(dir, "e2e.mjs", &[base, session, &shots, big])
    }

    /// `node dir/script args...`.
    fn spawn_script(dir: &Path, script: &str, args: &[&str]) -> Self {
        let mut child = Command::new("node")
            .arg(dir.join(script))
            .args(args)
            .current_dir(dir)
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .kill_on_drop(true)
            .spawn()
            .unwrap_or_else(|e| panic!("cannot start `node` ({e}): install Node.js 20 or newer"));
        let log = Transcript::default();
        let (tx, lines) = mpsc::unbounded_channel();
        let mut readers = Vec::new();
        if let Some(out) = child.stdout.take() {
            let log = log.clone();
            readers.push(tokio::spawn(async move {
                let mut out = BufReader::new(out).lines();
                while let Ok(Some(line)) = out.next_line().await {
                    log.push(format!("[e2e] {line}"));
                    let _ = tx.send(line);
                }
            }));
        }
        if let Some(err) = child.stderr.take() {
            let log = log.clone();
            readers.push(tokio::spawn(async move {
                let mut err = BufReader::new(err).lines();
                while let Ok(Some(line)) = err.next_line().await {
                    log.push(format!("[e2e stderr] {line}"));
                }
            }));
        }
        let stdin = child.stdin.take();
        Self {
            child,
            stdin,
            lines,
            readers,
            log,
        }
    }

    /// Waits for a line equal to `word`; fails with the transcript if the script exits or
    /// says something else first. The script gives up by itself if the page does not get
    /// there (each of its steps has a limit, and so has the whole script), so this wait
    /// ends either way.
    async fn expect_line(&mut self, word: &str) {
        match hang_guard(&format!("the e2e script saying {word}"), self.lines.recv()).await {
            Some(line) if line.trim() == word => {}
            Some(line) => panic!(
                "dashboard e2e: expected {word}, got {line:?}\n{}",
                self.finish_log().await
            ),
            None => panic!(
                "dashboard e2e: the script ended before {word}\n{}",
                self.finish_log().await
            ),
        }
    }

    async fn send(&mut self, line: &str) {
        self.log.push(format!("[test] {line}"));
        let ok = match self.stdin.as_mut() {
            Some(s) => {
                s.write_all(format!("{line}\n").as_bytes()).await.is_ok() && s.flush().await.is_ok()
            }
            None => false,
        };
        assert!(ok, "cannot write to the e2e script\n{}", self.log.text());
    }

    /// Waits until both output readers have reached the end of the script's output.
    async fn drain_output(&mut self) {
        for reader in self.readers.drain(..) {
            let _ = hang_guard("the e2e script's output closing", reader).await;
        }
    }

    /// Stops the script, then the whole transcript.
    async fn finish_log(&mut self) -> String {
        let _ = self.child.start_kill();
        let _ = hang_guard("the killed e2e script exiting", self.child.wait()).await;
        self.drain_output().await;
        self.log.text()
    }

    /// The script's exit status, once it has exited and its output is all read.
    async fn wait(&mut self) -> std::process::ExitStatus {
        let status = hang_guard("the e2e script exiting", self.child.wait()).await;
        match status {
            Ok(status) => {
                self.drain_output().await;
                status
            }
            Err(e) => panic!("dashboard e2e: wait failed: {e}\n{}", self.log.text()),
        }
    }
}

/// The robot and its session: posts a frame, applies the action.
struct Drive {
    client: reqwest::Client,
    url: String,
    room: Room,
    robot: Robot,
    seq: u64,
    last: Value,
}

impl Drive {
    async fn step(&mut self) -> &Value {
        self.seq += 1;
        let body = frame_json(self.seq, &self.robot, &self.room, &camera());
        let resp = self
            .client
            .post(&self.url)
            .json(&body)
            .send()
            .await
            .expect("post frame");
        assert_eq!(resp.status(), 200, "frame {}", self.seq);
        let d: Value = resp.json().await.expect("decision json");
        self.robot
            .apply(d["action"].as_str().unwrap_or(""), &self.room);
        self.last = d;
        &self.last
    }
}

fn prerequisites(dashboard_dir: &Path) {
    let fix = "run `bash scripts/test.sh`, which installs what the dashboard test needs";
    assert!(
        Path::new(CHROMIUM).exists(),
        "dashboard e2e: {CHROMIUM} is missing (Debian package `chromium`): {fix}"
    );
    assert!(
        dashboard_dir
            .join("node_modules/playwright-core/package.json")
            .exists(),
        "dashboard e2e: npm package playwright-core is missing from {}: {fix}",
        dashboard_dir.join("node_modules").display()
    );
    assert!(
        dashboard_dir
            .join("node_modules/axe-core/axe.min.js")
            .exists(),
        "dashboard e2e: npm package axe-core is missing from {}: {fix}",
        dashboard_dir.join("node_modules").display()
    );
    let node = std::process::Command::new("node").arg("--version").output();
    assert!(
        node.as_ref().is_ok_and(|o| o.status.success()),
        "dashboard e2e: `node` does not run ({node:?}): install Node.js 20 or newer"
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn dashboard_follows_a_session_in_a_real_browser() {
    let dashboard_dir = manifest_dir().join("tests/dashboard");
    prerequisites(&dashboard_dir);
    let shots = manifest_dir().join("target/dashboard-screenshots");
    let _ = std::fs::remove_dir_all(&shots);
    std::fs::create_dir_all(&shots).expect("screenshot dir");

    // LLM traffic for the fleet view's pool plots: a stub endpoint that answers every
    // prompt with a schema-valid reply, asked by the second session.
    let llm = llm_stub::start().await;
    // On a store, so that the closed session is read back after a restart (step 12b).
    let (store_url, store_dir) = common::store::sqlite_url("dashboard");
    let config = |llm_url: String, store_url: String| {
        move |cfg: &mut sgnav::config::Config| {
            cfg.llm.endpoints = vec![common::stub_endpoint(llm_url)];
            cfg.storage.url = store_url;
        }
    };
    let server = TestServer::start(config(llm.base_url.clone(), store_url.clone())).await;
    let client = reqwest::Client::new();
    let id = create_session(&client, &server, "bed", "fbe").await;
    let mut body = session_body("lamp", "sgnav");
    body["options"]["reasoner"] = json!("llm");
    let resp = client
        .post(server.url("/v1/sessions"))
        .json(&body)
        .send()
        .await
        .expect("create the LLM session");
    assert_eq!(resp.status(), 201, "create the LLM session");
    let big = resp.json::<Value>().await.expect("session")["session_id"]
        .as_str()
        .expect("session_id")
        .to_string();
    let drive_for = |session: &str| Drive {
        client: client.clone(),
        url: server.url(&format!("/v1/sessions/{session}/frames")),
        room: Room::simple(),
        robot: Robot::new([-2.2, -1.8], 0.0),
        seq: 0,
        last: Value::Null,
    };
    let mut drive = drive_for(&id);
    let mut other = drive_for(&big);
    other.step().await;
    // Until the bed is seen, so the map and the graph have something to show.
    while drive.last.get("goal_candidate").is_none() {
        assert!(drive.seq < 80, "the bed is seen within 80 frames");
        drive.step().await;
    }
    let seen_at = drive.seq;

    let mut script = Script::spawn(&dashboard_dir, &server.base, &id, &shots, &big);
    script.expect_line("READY").await;

    // The page is live: the rest of the run, at least a few decisions, until done. They
    // go out as fast as the service answers; the page's event stream buffers them, and
    // the script waits for the page to show the last one.
    loop {
        let d = drive.step().await;
        let done = d["mode"] == "done";
        if (done && drive.seq >= seen_at + 3) || drive.seq >= 300 {
            break;
        }
    }
    let last = drive.last.clone();
    assert_eq!(last["mode"], "done", "the run ends at the bed: {last}");
    let expected = json!({
        "summary": last["explanation"]["summary"],
        "step": last["step"],
        "seq": last["seq"],
    });
    script.send(&format!("LAST {expected}")).await;

    // Traffic for the fleet view, until the page has plotted it.
    script.expect_line("FLEET").await;
    loop {
        other.step().await;
        match script.lines.try_recv() {
            Ok(line) if line.trim() == "PLOTTED" => break,
            Ok(line) => panic!(
                "dashboard e2e: expected PLOTTED, got {line:?}\n{}",
                script.finish_log().await
            ),
            Err(mpsc::error::TryRecvError::Empty) => {}
            Err(mpsc::error::TryRecvError::Disconnected) => panic!(
                "dashboard e2e: the script ended before PLOTTED\n{}",
                script.finish_log().await
            ),
        }
        assert!(
            other.seq < 20_000,
            "the fleet view plots the traffic of 20,000 frames"
        );
    }
    assert!(
        llm.answered() > 0,
        "the LLM session asked the stub endpoint"
    );
    script.send("DRIVEN").await;

    script.expect_line("DELETE").await;
    let resp = client
        .delete(server.url(&format!("/v1/sessions/{id}")))
        .send()
        .await
        .expect("delete");
    assert_eq!(resp.status(), 204, "delete session");
    script.send("DELETED").await;

    script.expect_line("RESTART").await;
    server.stop().await.expect("clean stop before the restart");
    let server = TestServer::start(config(llm.base_url.clone(), store_url)).await;
    script.send(&format!("RESTARTED {}", server.base)).await;

    let status = script.wait().await;
    let log = script.log.text();
    println!("{log}");
    assert!(
        status.success(),
        "dashboard e2e failed ({status}); screenshots in {}\n{log}",
        shots.display()
    );
    for name in [
        "sessions-1280x800.png",
        "sessions-400x800.png",
        "session-1280x800.png",
        "session-400x800.png",
        "fleet-1280x800.png",
        "fleet-400x800.png",
        "graph-300-1280x800.png",
        "graph-explained-1280x800.png",
        "session-closed-1280x800.png",
        "session-closed-400x800.png",
        "session-closed-restarted-1280x800.png",
        "session-closed-restarted-400x800.png",
    ] {
        assert!(shots.join(name).exists(), "screenshot {name}");
    }
    server.stop().await.expect("clean stop");
    let _ = std::fs::remove_dir_all(&store_dir);
}

/// With keys configured: the page asks for a key, keeps it for the tab, opens the event
/// stream with a ticket and shows a decision that arrives on it (`tests/dashboard/auth.mjs`).
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn dashboard_asks_for_a_viewer_key_and_streams_with_a_ticket() {
    const ROBOT: &str = "sgk_dashboard_test_robot";
    const VIEWER: &str = "sgk_dashboard_test_viewer";
    let dashboard_dir = manifest_dir().join("tests/dashboard");
    prerequisites(&dashboard_dir);
    let server = TestServer::start(|cfg| {
        cfg.auth.keys = [
            ("r1", sgnav::auth::Role::Robot, ROBOT),
            ("dash", sgnav::auth::Role::Viewer, VIEWER),
        ]
        .iter()
        .map(|(name, role, key)| common::key_config(name, *role, key))
        .collect();
    })
    .await;
    let client = reqwest::Client::new();
    let resp = client
        .post(server.url("/v1/sessions"))
        .bearer_auth(ROBOT)
        .json(&session_body("bed", "fbe"))
        .send()
        .await
        .expect("create");
    assert_eq!(resp.status(), 201);
    let id = resp.json::<Value>().await.expect("json")["session_id"]
        .as_str()
        .expect("id")
        .to_string();
    let mut script = Script::spawn_script(&dashboard_dir, "auth.mjs", &[&server.base, &id, VIEWER]);
    script.expect_line("LIVE").await;
    let robot = Robot::new([-2.2, -1.8], 0.0);
    let resp = client
        .post(server.url(&format!("/v1/sessions/{id}/frames")))
        .bearer_auth(ROBOT)
        .json(&frame_json(1, &robot, &Room::simple(), &camera()))
        .send()
        .await
        .expect("frame");
    assert_eq!(resp.status(), 200);
    script.send("POSTED").await;
    let status = script.wait().await;
    let log = script.log.text();
    println!("{log}");
    assert!(
        status.success(),
        "dashboard auth e2e failed ({status})\n{log}"
    );
    server.stop().await.expect("clean stop");
}
