//! Bad input over real HTTP: each gets its documented status and problem type, and the
//! server keeps serving another live session throughout.

// Test code: a failure should be loud, so unwrap, expect and panic are fine here.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

mod common;

use common::world::{Robot, Room};
use common::{TestServer, b64, camera, create_session, frame_json};
use serde_json::{Value, json};

async fn problem(resp: reqwest::Response) -> (u16, Value) {
    let status = resp.status().as_u16();
    let ct = resp
        .headers()
        .get("content-type")
        .and_then(|v| v.to_str().ok())
        .unwrap_or("")
        .to_string();
    assert_eq!(ct, "application/problem+json", "status {status}");
    let body: Value = resp.json().await.expect("problem json");
    assert_eq!(body["status"], status);
    assert!(
        body["title"].is_string() && body["detail"].is_string(),
        "{body}"
    );
    (status, body)
}

fn problem_type(v: &Value) -> &str {
    v["type"].as_str().unwrap_or("")
}

struct Fixture {
    server: TestServer,
    client: reqwest::Client,
    victim: String,
    bystander: String,
    room: Room,
    robot: Robot,
}

impl Fixture {
    async fn new() -> Self {
        let server = TestServer::start(|c| c.server.max_body_bytes = 1024 * 1024).await;
        let client = reqwest::Client::new();
        let victim = create_session(&client, &server, "chair", "fbe").await;
        let bystander = create_session(&client, &server, "chair", "fbe").await;
        Self {
            server,
            client,
            victim,
            bystander,
            room: Room::simple(),
            robot: Robot::new([-2.0, -1.5], 0.3),
        }
    }

    fn frames_url(&self, id: &str) -> String {
        self.server.url(&format!("/v1/sessions/{id}/frames"))
    }

    fn good_frame(&self, seq: u64) -> Value {
        frame_json(seq, &self.robot, &self.room, &camera())
    }

    async fn post_raw(&self, id: &str, body: impl Into<reqwest::Body>) -> reqwest::Response {
        self.client
            .post(self.frames_url(id))
            .header("content-type", "application/json")
            .body(body)
            .send()
            .await
            .expect("send")
    }

    async fn post(&self, id: &str, body: &Value) -> reqwest::Response {
        self.client
            .post(self.frames_url(id))
            .json(body)
            .send()
            .await
            .expect("send")
    }

    /// The other session still gets decisions.
    async fn bystander_ok(&self, seq: u64) {
        let resp = self.post(&self.bystander, &self.good_frame(seq)).await;
        assert_eq!(resp.status(), 200, "bystander keeps working");
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn bad_frames_get_typed_problems_and_other_sessions_keep_working() {
    let f = Fixture::new().await;
    let mut bystander_seq = 0;
    let mut next = || {
        bystander_seq += 1;
        bystander_seq
    };

    // Malformed JSON: 400.
    let (s, p) = problem(f.post_raw(&f.victim, "{\"seq\": 1, ").await).await;
    assert_eq!(
        (s, problem_type(&p)),
        (400, "urn:sgnav:problem:malformed-request")
    );
    f.bystander_ok(next()).await;

    // Wrong type for a field: 400 naming the field.
    let mut body = f.good_frame(1);
    body["seq"] = json!("one");
    let (s, p) = problem(f.post(&f.victim, &body).await).await;
    assert_eq!(
        (s, problem_type(&p)),
        (400, "urn:sgnav:problem:malformed-request")
    );
    assert_eq!(p["field"], "seq");

    // Wrong base64: 400 at depth.data.
    let mut body = f.good_frame(1);
    body["depth"]["data"] = json!("%%% not base64 %%%");
    let (s, p) = problem(f.post(&f.victim, &body).await).await;
    assert_eq!(
        (s, problem_type(&p)),
        (400, "urn:sgnav:problem:malformed-request")
    );
    assert_eq!(p["field"], "depth.data");
    f.bystander_ok(next()).await;

    // Depth size mismatch: 422.
    let small = sgnav_codec::encode_png16_mm(&vec![1.0; 16 * 12], 16, 12).expect("png");
    let mut body = f.good_frame(1);
    body["depth"]["data"] = json!(b64(&small));
    let (s, p) = problem(f.post(&f.victim, &body).await).await;
    assert_eq!(
        (s, problem_type(&p)),
        (422, "urn:sgnav:problem:invalid-input")
    );
    assert!(p["detail"].as_str().unwrap_or("").contains("16x12"), "{p}");

    // Unknown depth encoding: 422.
    let mut body = f.good_frame(1);
    body["depth"]["encoding"] = json!("exr");
    let (s, p) = problem(f.post(&f.victim, &body).await).await;
    assert_eq!(
        (s, problem_type(&p)),
        (422, "urn:sgnav:problem:invalid-input")
    );

    // NaN pose, written the way Python's json.dumps writes it: 422 at pose.position.
    let body = f.good_frame(1).to_string();
    let pos_start = body.find("\"position\":[").expect("position") + "\"position\":[".len();
    let nan_body = format!(
        "{}NaN{}",
        &body[..pos_start],
        &body[body[pos_start..]
            .find(',')
            .map(|i| pos_start + i)
            .unwrap_or(pos_start)..]
    );
    let (s, p) = problem(f.post_raw(&f.victim, nan_body).await).await;
    assert_eq!(
        (s, problem_type(&p)),
        (422, "urn:sgnav:problem:invalid-input")
    );
    assert!(
        p["field"]
            .as_str()
            .unwrap_or("")
            .starts_with("pose.position"),
        "{p}"
    );

    // Zero quaternion: 422 at pose.orientation.
    let mut body = f.good_frame(1);
    body["pose"]["orientation"] = json!([0.0, 0.0, 0.0, 0.0]);
    let (s, p) = problem(f.post(&f.victim, &body).await).await;
    assert_eq!(
        (s, problem_type(&p)),
        (422, "urn:sgnav:problem:invalid-input")
    );
    assert_eq!(p["field"], "pose.orientation");

    // Non-unit quaternion beyond 1e-3: 422.
    let mut body = f.good_frame(1);
    body["pose"]["orientation"] = json!([0.0, 0.0, 0.0, 0.9]);
    let (s, _) = problem(f.post(&f.victim, &body).await).await;
    assert_eq!(s, 422);
    f.bystander_ok(next()).await;

    // Bad detection: score out of range.
    let mut body = f.good_frame(1);
    body["detections"] = json!([{"label": "chair", "score": 1.5, "bbox": [1, 1, 10, 10]}]);
    let (s, p) = problem(f.post(&f.victim, &body).await).await;
    assert_eq!(
        (s, problem_type(&p)),
        (422, "urn:sgnav:problem:invalid-input")
    );
    assert!(
        p["field"]
            .as_str()
            .unwrap_or("")
            .starts_with("detections[0]"),
        "{p}"
    );

    // An optional part that is present but null is malformed, not absent (API fuzzing).
    let mut body = f.good_frame(1);
    body["rgb"] = Value::Null;
    let (s, p) = problem(f.post(&f.victim, &body).await).await;
    assert_eq!((s, p["field"].as_str()), (400, Some("rgb")), "{p}");
    f.bystander_ok(next()).await;

    // Unknown session: 404.
    let (s, p) = problem(f.post(&"0".repeat(32), &f.good_frame(1)).await).await;
    assert_eq!(
        (s, problem_type(&p)),
        (404, "urn:sgnav:problem:session-not-found")
    );

    // Oversize body: 413.
    let huge = format!("{{\"pad\":\"{}\"}}", "x".repeat(2 * 1024 * 1024));
    let (s, p) = problem(f.post_raw(&f.victim, huge).await).await;
    assert_eq!(
        (s, problem_type(&p)),
        (413, "urn:sgnav:problem:payload-too-large")
    );
    f.bystander_ok(next()).await;

    // A good frame, then the same seq again (replayed decision), then an older seq (409).
    let first = f.post(&f.victim, &f.good_frame(5)).await;
    assert_eq!(first.status(), 200);
    let first: Value = first.json().await.expect("decision");
    let again = f.post(&f.victim, &f.good_frame(5)).await;
    assert_eq!(again.status(), 200, "duplicate seq replays the decision");
    let again: Value = again.json().await.expect("decision");
    assert_eq!(first, again, "replay is byte-for-byte the same decision");
    let (s, p) = problem(f.post(&f.victim, &f.good_frame(4)).await).await;
    assert_eq!(
        (s, problem_type(&p)),
        (409, "urn:sgnav:problem:stale-sequence")
    );
    let info: Value = f
        .server
        .get_json(&format!("/v1/sessions/{}", f.victim))
        .await;
    assert_eq!(info["frames"], 1, "only the one good frame was processed");
    f.bystander_ok(next()).await;

    // Rejections are counted by problem type.
    let metrics = f.server.get_text("/metrics").await;
    assert!(
        metrics
            .contains("sgnav_rejected_inputs_total{problem=\"invalid-input\",transport=\"http\"}"),
        "{metrics}"
    );
    assert!(metrics.contains("sgnav_frames_total{outcome=\"accepted\"}"));
    for stage in ["decode", "map", "plan"] {
        assert!(
            metrics
                .lines()
                .any(|l| l.starts_with("sgnav_stage_duration_seconds_count")
                    && l.contains(&format!("stage=\"{stage}\""))),
            "{stage} histogram: {metrics}"
        );
    }
    assert!(metrics.contains("sgnav_active_sessions 2"));
    f.server.stop().await.expect("clean stop");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn bad_session_requests_are_rejected_clearly() {
    let server = TestServer::start(|_| {}).await;
    let client = reqwest::Client::new();
    let post = |body: Value| client.post(server.url("/v1/sessions")).json(&body).send();

    let (s, p) = problem(
        post(json!({"goal": "", "camera": {"width": 640, "height": 480, "hfov_deg": 79}}))
            .await
            .expect("send"),
    )
    .await;
    assert_eq!((s, p["field"].as_str()), (422, Some("goal")));
    let (s, p) = problem(
        post(json!({"goal": "bed", "camera": {"width": 640, "height": 480}}))
            .await
            .expect("send"),
    )
    .await;
    assert_eq!((s, p["field"].as_str()), (422, Some("camera")));
    let (s, p) = problem(
        post(json!({"goal": "bed", "camera": {"width": 640, "height": 480, "hfov_deg": 79}, "options": {"reasoner": "llm"}}))
            .await
            .expect("send"),
    )
    .await;
    assert_eq!(
        (s, problem_type(&p)),
        (422, "urn:sgnav:problem:unsupported-option")
    );
    assert!(
        p["detail"].as_str().unwrap_or("").contains("not available"),
        "{p}"
    );
    let (s, p) = problem(post(json!({"goal": "bed", "camera": {"width": 640, "height": 480, "hfov_deg": 79}, "colour": 1})).await.expect("send")).await;
    assert_eq!(
        (s, problem_type(&p)),
        (400, "urn:sgnav:problem:malformed-request")
    );

    let (s, p) = problem(
        client
            .get(server.url("/v1/nothing"))
            .send()
            .await
            .expect("send"),
    )
    .await;
    assert_eq!(
        (s, problem_type(&p)),
        (404, "urn:sgnav:problem:route-not-found")
    );
    let (s, p) = problem(
        client
            .put(server.url("/v1/sessions"))
            .send()
            .await
            .expect("send"),
    )
    .await;
    assert_eq!(
        (s, problem_type(&p)),
        (405, "urn:sgnav:problem:method-not-allowed")
    );
    let (s, _) = problem(
        client
            .delete(server.url("/v1/sessions/nope"))
            .send()
            .await
            .expect("send"),
    )
    .await;
    assert_eq!(s, 404);
    server.stop().await.expect("clean stop");
}
