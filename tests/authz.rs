//! The authorization matrix: every route, every role, the session's owner and another
//! robot, no key and an unknown key, over HTTP and gRPC, each asserted against the table
//! in the README's Security section (read from README.md, so the documentation and the
//! code cannot drift apart). Also: event-stream tickets, the secure-by-default start-up
//! rule, and that robots list only their own sessions.

// Test code: a failure should be loud, so unwrap, expect and panic are fine here.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

mod common;

use common::world::{Robot, Room};
use common::{TestServer, camera, frame_json, session_body};
use serde_json::Value;
use sgnav::api::pb;
use sgnav::api::pb::navigator_client::NavigatorClient;
use sgnav::auth::{KeyConfig, Role};
use std::collections::BTreeMap;
use tonic::Code;
use tonic::transport::Channel;

const OWNER: &str = "sgk_owner_robot_key";
const OTHER: &str = "sgk_other_robot_key";
const VIEWER: &str = "sgk_dashboard_viewer_key";
const ADMIN: &str = "sgk_operator_admin_key";
const UNKNOWN: &str = "sgk_not_configured";

/// The columns of the README table, in order.
const CALLERS: [&str; 6] = [
    "no key",
    "unknown key",
    "robot (owner)",
    "robot (other)",
    "viewer",
    "admin",
];

fn key_of(caller: &str) -> Option<&'static str> {
    match caller {
        "no key" => None,
        "unknown key" => Some(UNKNOWN),
        "robot (owner)" => Some(OWNER),
        "robot (other)" => Some(OTHER),
        "viewer" => Some(VIEWER),
        "admin" => Some(ADMIN),
        other => panic!("unknown column {other:?}"),
    }
}

fn keys() -> Vec<KeyConfig> {
    [
        ("r1", Role::Robot, OWNER),
        ("r2", Role::Robot, OTHER),
        ("dash", Role::Viewer, VIEWER),
        ("ops", Role::Admin, ADMIN),
    ]
    .iter()
    .map(|(name, role, key)| common::key_config(name, *role, key))
    .collect()
}

async fn keyed_server() -> TestServer {
    TestServer::start(|c| c.auth.keys = keys()).await
}

/// One row of the table: the route, its gRPC method ("—" for none) and the expected
/// cell per caller (e.g. "403", "200 own").
struct Row {
    route: String,
    grpc: String,
    cells: BTreeMap<&'static str, String>,
}

fn matrix() -> Vec<Row> {
    let readme = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/README.md"))
        .expect("README.md");
    let start = readme
        .find("<!-- authz-matrix")
        .expect("the README has the authorization matrix");
    let end = readme[start..]
        .find("<!-- /authz-matrix -->")
        .expect("the matrix ends")
        + start;
    let mut lines = readme[start..end]
        .lines()
        .filter(|l| l.starts_with('|'))
        .map(|l| {
            l.trim_matches('|')
                .split('|')
                .map(|c| c.trim().trim_matches('`').to_string())
                .collect::<Vec<String>>()
        });
    let header = lines.next().expect("header");
    assert_eq!(header[2..], CALLERS.map(String::from), "matrix columns");
    let rows: Vec<Row> = lines
        .filter(|cells| !cells[0].starts_with("---"))
        .map(|cells| {
            assert_eq!(cells.len(), 8, "row {cells:?}");
            Row {
                route: cells[0].clone(),
                grpc: cells[1].clone(),
                cells: CALLERS
                    .iter()
                    .zip(&cells[2..])
                    .map(|(c, v)| (*c, v.clone()))
                    .collect(),
            }
        })
        .collect();
    assert!(rows.len() >= 15, "the matrix has every route");
    rows
}

fn with_key(rb: reqwest::RequestBuilder, key: Option<&str>) -> reqwest::RequestBuilder {
    match key {
        Some(k) => rb.bearer_auth(k),
        None => rb,
    }
}

/// A fresh session owned by r1 (the "robot (owner)" key).
async fn owned_session(http: &reqwest::Client, server: &TestServer) -> String {
    let resp = http
        .post(server.url("/v1/sessions"))
        .bearer_auth(OWNER)
        .json(&session_body("bed", "fbe"))
        .send()
        .await
        .unwrap();
    assert_eq!(resp.status(), 201);
    let v: Value = resp.json().await.unwrap();
    assert_eq!(v["owner"], "r1", "the session records its owner");
    v["session_id"].as_str().unwrap().to_string()
}

fn frame_body(seq: u64) -> Value {
    frame_json(
        seq,
        &Robot::new([-2.2, -1.8], 0.0),
        &Room::simple(),
        &camera(),
    )
}

/// Calls `route` over HTTP as `key` on session `id` and returns the status and body.
async fn call_http(
    http: &reqwest::Client,
    server: &TestServer,
    route: &str,
    id: &str,
    key: Option<&str>,
) -> (u16, String) {
    let (method, path) = route.split_once(' ').expect("METHOD path");
    let url = server.url(&path.replace("{id}", id));
    let rb = match method {
        "GET" => http.get(&url),
        "DELETE" => http.delete(&url),
        "POST" if path == "/v1/sessions" => http.post(&url).json(&session_body("bed", "fbe")),
        "POST" if path.ends_with("/frames") => http.post(&url).json(&frame_body(1)),
        "POST" => http.post(&url),
        other => panic!("method {other}"),
    };
    let resp = with_key(rb, key).send().await.unwrap();
    let status = resp.status().as_u16();
    if path.ends_with("/events") && status == 200 {
        // An event stream: the status is the answer; the body never ends.
        return (status, String::new());
    }
    (status, resp.text().await.unwrap())
}

/// The session ids a listing body holds.
fn listed(body: &str) -> Vec<String> {
    let v: Value = serde_json::from_str(body).unwrap();
    v["sessions"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| s["session_id"].as_str().unwrap().to_string())
        .collect()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn every_route_and_role_over_http_matches_the_readme() {
    let server = keyed_server().await;
    let http = reqwest::Client::new();
    // A session of the other robot, so "own" and "all" listings differ.
    let others = http
        .post(server.url("/v1/sessions"))
        .bearer_auth(OTHER)
        .json(&session_body("chair", "fbe"))
        .send()
        .await
        .unwrap();
    assert_eq!(others.status(), 201);
    let others_id = others.json::<Value>().await.unwrap()["session_id"]
        .as_str()
        .unwrap()
        .to_string();
    let mut checked = 0;
    for row in matrix() {
        for caller in CALLERS {
            let expected = &row.cells[caller];
            let id = owned_session(&http, &server).await;
            let (status, body) = call_http(&http, &server, &row.route, &id, key_of(caller)).await;
            let want: u16 = expected[..3].parse().expect("a status");
            assert_eq!(
                status, want,
                "{} as {caller}: expected {expected}, got {status}: {body}",
                row.route
            );
            if want == 401 {
                assert!(body.contains("urn:sgnav:problem:unauthenticated"), "{body}");
            }
            if want == 403 {
                assert!(body.contains("urn:sgnav:problem:forbidden"), "{body}");
            }
            match expected.get(4..) {
                Some("own") => {
                    let ids = listed(&body);
                    let mine = caller == "robot (owner)";
                    assert_eq!(ids.contains(&id), mine, "{caller} sees r1's session");
                    assert_eq!(
                        ids.contains(&others_id),
                        !mine,
                        "{caller} sees r2's session"
                    );
                }
                Some("all") => {
                    let ids = listed(&body);
                    assert!(ids.contains(&id) && ids.contains(&others_id), "{body}");
                }
                Some(other) => panic!("unknown qualifier {other:?}"),
                None => {}
            }
            checked += 1;
        }
    }
    assert_eq!(checked, matrix().len() * CALLERS.len());
    server.stop().await.unwrap();
}

async fn grpc_client(server: &TestServer) -> NavigatorClient<Channel> {
    NavigatorClient::connect(server.base.clone()).await.unwrap()
}

fn req<T>(msg: T, key: Option<&str>) -> tonic::Request<T> {
    let mut r = tonic::Request::new(msg);
    if let Some(k) = key {
        r.metadata_mut()
            .insert("authorization", format!("Bearer {k}").parse().unwrap());
    }
    r
}

fn grpc_frame() -> pb::Frame {
    common::grpc_frame(
        1,
        &Robot::new([-2.2, -1.8], 0.0),
        &Room::simple(),
        &camera(),
    )
}

/// Calls `method` over gRPC as `key` on session `id`; the code, and for listings the ids.
async fn call_grpc(
    grpc: &mut NavigatorClient<Channel>,
    health: &mut tonic_health::pb::health_client::HealthClient<Channel>,
    method: &str,
    id: &str,
    key: Option<&str>,
) -> (Code, Vec<String>) {
    let sid = id.to_string();
    let code = |r: Result<(), tonic::Status>| r.err().map_or(Code::Ok, |s| s.code());
    match method {
        "CreateSession" => (
            code(
                grpc.create_session(req(common::grpc_create_request("bed"), key))
                    .await
                    .map(|_| ()),
            ),
            Vec::new(),
        ),
        "ListSessions" => match grpc
            .list_sessions(req(pb::ListSessionsRequest::default(), key))
            .await
        {
            Ok(r) => (
                Code::Ok,
                r.into_inner()
                    .sessions
                    .into_iter()
                    .map(|s| s.session_id)
                    .collect(),
            ),
            Err(s) => (s.code(), Vec::new()),
        },
        "GetSession" => (
            code(
                grpc.get_session(req(pb::GetSessionRequest { session_id: sid }, key))
                    .await
                    .map(|_| ()),
            ),
            Vec::new(),
        ),
        "SubmitFrame" => (
            code(
                grpc.submit_frame(req(
                    pb::SubmitFrameRequest {
                        session_id: sid,
                        frame: Some(grpc_frame()),
                    },
                    key,
                ))
                .await
                .map(|_| ()),
            ),
            Vec::new(),
        ),
        "GetGraph" => (
            code(
                grpc.get_graph(req(
                    pb::GetGraphRequest {
                        session_id: sid,
                        version: None,
                    },
                    key,
                ))
                .await
                .map(|_| ()),
            ),
            Vec::new(),
        ),
        "ListDecisions" => (
            code(
                grpc.list_decisions(req(
                    pb::ListDecisionsRequest {
                        session_id: sid,
                        ..Default::default()
                    },
                    key,
                ))
                .await
                .map(|_| ()),
            ),
            Vec::new(),
        ),
        "GetMap" => (
            code(
                grpc.get_map(req(
                    pb::GetMapRequest {
                        session_id: sid,
                        step: None,
                    },
                    key,
                ))
                .await
                .map(|_| ()),
            ),
            Vec::new(),
        ),
        "DeleteSession" => (
            code(
                grpc.delete_session(req(pb::DeleteSessionRequest { session_id: sid }, key))
                    .await
                    .map(|_| ()),
            ),
            Vec::new(),
        ),
        "grpc.health.v1.Health/Check" => (
            code(
                health
                    .check(req(tonic_health::pb::HealthCheckRequest::default(), key))
                    .await
                    .map(|_| ()),
            ),
            Vec::new(),
        ),
        other => panic!("no gRPC call for {other:?}"),
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn every_grpc_method_and_role_matches_the_readme() {
    let server = keyed_server().await;
    let http = reqwest::Client::new();
    let mut grpc = grpc_client(&server).await;
    let channel = Channel::from_shared(server.base.clone())
        .unwrap()
        .connect()
        .await
        .unwrap();
    let mut health = tonic_health::pb::health_client::HealthClient::new(channel);
    let mut checked = 0;
    for row in matrix().into_iter().filter(|r| r.grpc != "—") {
        for caller in CALLERS {
            let expected = &row.cells[caller];
            let id = owned_session(&http, &server).await;
            let (code, ids) =
                call_grpc(&mut grpc, &mut health, &row.grpc, &id, key_of(caller)).await;
            let want = match &expected[..3] {
                "401" => Code::Unauthenticated,
                "403" => Code::PermissionDenied,
                s if s.starts_with('2') => Code::Ok,
                other => panic!("no gRPC code for {other}"),
            };
            assert_eq!(code, want, "{} as {caller}: expected {expected}", row.grpc);
            match expected.get(4..) {
                Some("own") => {
                    assert_eq!(ids.contains(&id), caller == "robot (owner)", "{caller}");
                    assert!(ids.len() <= matrix().len() * CALLERS.len() + 1);
                }
                Some("all") => assert!(ids.contains(&id), "{caller}"),
                _ => {}
            }
            checked += 1;
        }
    }
    assert_eq!(
        checked,
        9 * CALLERS.len(),
        "every gRPC row of the matrix ran"
    );
    server.stop().await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn navigate_answers_a_frame_for_someone_elses_session_in_band() {
    let server = keyed_server().await;
    let http = reqwest::Client::new();
    let id = owned_session(&http, &server).await;
    let mut grpc = grpc_client(&server).await;
    let (tx, rx) = tokio::sync::mpsc::channel::<pb::NavigateRequest>(4);
    let mut responses = grpc
        .navigate(req(
            tokio_stream::wrappers::ReceiverStream::new(rx),
            Some(OTHER),
        ))
        .await
        .unwrap()
        .into_inner();
    tx.send(pb::NavigateRequest {
        session_id: id.clone(),
        frame: Some(grpc_frame()),
    })
    .await
    .unwrap();
    let first = responses.message().await.unwrap().unwrap();
    match first.result {
        Some(pb::navigate_response::Result::Problem(p)) => {
            assert_eq!(p.r#type, "urn:sgnav:problem:forbidden");
            assert_eq!(p.status, 403);
        }
        other => panic!("expected a forbidden problem, got {other:?}"),
    }
    drop(tx);
    assert!(
        responses.message().await.unwrap().is_none(),
        "stream ends cleanly"
    );
    // Without a key the stream is refused outright.
    let (_tx, rx) = tokio::sync::mpsc::channel::<pb::NavigateRequest>(1);
    let err = grpc
        .navigate(req(tokio_stream::wrappers::ReceiverStream::new(rx), None))
        .await
        .expect_err("refused");
    assert_eq!(err.code(), Code::Unauthenticated);
    server.stop().await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn event_stream_tickets_open_one_session_for_a_while() {
    let server = keyed_server().await;
    let http = reqwest::Client::new();
    let id = owned_session(&http, &server).await;
    let second = owned_session(&http, &server).await;
    let ticket = |key: &'static str, sid: String| {
        let http = http.clone();
        let url = server.url(&format!("/v1/sessions/{sid}/events/ticket"));
        async move { http.post(url).bearer_auth(key).send().await.unwrap() }
    };
    let resp = ticket(VIEWER, id.clone()).await;
    assert_eq!(resp.status(), 200);
    let body: Value = resp.json().await.unwrap();
    let t = body["ticket"].as_str().unwrap().to_string();
    assert!(!t.contains(VIEWER), "a ticket is not the key");
    assert!(body["expires_at_s"].as_f64().unwrap() > sgnav::session::unix_now_s());
    let events = |sid: &str, t: &str| {
        let url = server.url(&format!("/v1/sessions/{sid}/events?ticket={t}"));
        let http = http.clone();
        async move { http.get(url).send().await.unwrap() }
    };
    let resp = events(&id, &t).await;
    assert_eq!(resp.status(), 200);
    assert_eq!(
        resp.headers()["content-type"].to_str().unwrap(),
        "text/event-stream"
    );
    drop(resp);
    assert_eq!(events(&second, &t).await.status(), 401, "another session");
    assert_eq!(events(&id, "forged.ticket").await.status(), 401);
    // A ticket opens only the event stream, nothing else.
    let graph = http
        .get(server.url(&format!("/v1/sessions/{id}/graph?ticket={t}")))
        .send()
        .await
        .unwrap();
    assert_eq!(graph.status(), 401);
    // Another robot cannot get one for r1's session.
    assert_eq!(ticket(OTHER, id.clone()).await.status(), 403);
    server.stop().await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn expired_tickets_are_refused() {
    let server = TestServer::start(|c| {
        c.auth.keys = keys();
        c.auth.ticket_ttl_s = 1e-6;
    })
    .await;
    let http = reqwest::Client::new();
    let id = owned_session(&http, &server).await;
    let body: Value = http
        .post(server.url(&format!("/v1/sessions/{id}/events/ticket")))
        .bearer_auth(VIEWER)
        .send()
        .await
        .unwrap()
        .json()
        .await
        .unwrap();
    let expires_at_s = body["expires_at_s"].as_f64().unwrap();
    // The ticket expired at issue (to the millisecond); wait on the clock only until then.
    common::eventually("the ticket's expiry has passed", || async {
        sgnav::session::unix_now_s() > expires_at_s
    })
    .await;
    let t = body["ticket"].as_str().unwrap();
    let resp = http
        .get(server.url(&format!("/v1/sessions/{id}/events?ticket={t}")))
        .send()
        .await
        .unwrap();
    assert_eq!(resp.status(), 401);
    server.stop().await.unwrap();
}

#[test]
fn no_keys_off_loopback_refuses_to_start_unless_insecure() {
    let mut cfg = sgnav::config::Config::default();
    cfg.server.listen = "0.0.0.0:8080".to_string();
    let err = cfg.validate().expect_err("refused").to_string();
    assert!(err.contains("without API keys"), "{err}");
    assert!(err.contains("--insecure"), "{err}");
    cfg.auth.insecure = true;
    cfg.validate().unwrap();
    cfg.auth.insecure = false;
    cfg.auth.keys = keys();
    cfg.validate().unwrap();
    // Loopback without keys is fine: authentication is simply off there.
    let local = sgnav::config::Config::default();
    assert!(local.server.listen.starts_with("127.0.0.1"));
    local.validate().unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn metrics_can_be_opened_to_scrapers() {
    let server = TestServer::start(|c| {
        c.auth.keys = keys();
        c.auth.metrics = sgnav::auth::MetricsAccess::Open;
    })
    .await;
    let resp = reqwest::get(server.url("/metrics")).await.unwrap();
    assert_eq!(resp.status(), 200);
    // Refused requests are counted by problem type.
    let refused = reqwest::get(server.url("/v1/sessions")).await.unwrap();
    assert_eq!(refused.status(), 401);
    assert_eq!(
        refused.headers()["www-authenticate"].to_str().unwrap(),
        "Bearer realm=\"sgnav\""
    );
    let text = server.get_text("/metrics").await;
    let n = common::metric(
        &text,
        "sgnav_rejected_inputs_total{problem=\"unauthenticated\",transport=\"http\"}",
    );
    assert_eq!(n, Some(1.0), "{text}");
    server.stop().await.unwrap();
}
