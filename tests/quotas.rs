//! Per-key quotas and exact session limits, through the real server: a key over its live
//! sessions or its frame rate gets 429 `quota-exceeded` with Retry-After (gRPC
//! RESOURCE_EXHAUSTED) while another key is untouched; a session past its LLM question
//! budget keeps being served by the embedded reasoner; `session.max_sessions` and a key's
//! `max_sessions` hold exactly when many creates race.

// Test code: a failure should be loud, so unwrap, expect and panic are fine here.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

mod common;

use common::world::{Robot, Room};
use common::{TestServer, camera, eventually, frame_json, key_config, llm_stub, session_body};
use serde_json::{Value, json};
use sgnav::api::pb;
use sgnav::api::pb::navigator_client::NavigatorClient;
use sgnav::auth::{Quota, Role};
use tonic::Code;

const LIMITED: &str = "sgk_quota_limited_robot";
const FREE: &str = "sgk_quota_unlimited_robot";

fn keys(quota: Quota) -> Vec<sgnav::auth::KeyConfig> {
    let mut limited = key_config("limited", Role::Robot, LIMITED);
    limited.quota = Some(quota);
    vec![limited, key_config("free", Role::Robot, FREE)]
}

async fn create(http: &reqwest::Client, server: &TestServer, key: &str) -> reqwest::Response {
    http.post(server.url("/v1/sessions"))
        .bearer_auth(key)
        .json(&session_body("bed", "fbe"))
        .send()
        .await
        .unwrap()
}

async fn problem(resp: reqwest::Response) -> (u16, Option<String>, Value) {
    let status = resp.status().as_u16();
    let retry = resp
        .headers()
        .get("retry-after")
        .map(|v| v.to_str().unwrap().to_string());
    (status, retry, resp.json().await.unwrap())
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_key_over_its_live_sessions_waits_and_others_do_not() {
    let server = TestServer::start(|c| {
        c.auth.keys = keys(Quota {
            max_sessions: 2,
            ..Quota::default()
        })
    })
    .await;
    let http = reqwest::Client::new();
    let mut ids = Vec::new();
    for _ in 0..2 {
        let resp = create(&http, &server, LIMITED).await;
        assert_eq!(resp.status(), 201);
        ids.push(
            resp.json::<Value>().await.unwrap()["session_id"]
                .as_str()
                .unwrap()
                .to_string(),
        );
    }
    let (status, retry, body) = problem(create(&http, &server, LIMITED).await).await;
    assert_eq!(status, 429, "{body}");
    assert_eq!(body["type"], "urn:sgnav:problem:quota-exceeded");
    assert_eq!(retry.as_deref(), Some("1"));
    for _ in 0..3 {
        assert_eq!(
            create(&http, &server, FREE).await.status(),
            201,
            "another key"
        );
    }
    // The same over gRPC.
    let mut grpc = NavigatorClient::connect(server.base.clone()).await.unwrap();
    let mut req = tonic::Request::new(common::grpc_create_request("bed"));
    req.metadata_mut().insert(
        "authorization",
        format!("Bearer {LIMITED}").parse().unwrap(),
    );
    let status = grpc.create_session(req).await.expect_err("over quota");
    assert_eq!(status.code(), Code::ResourceExhausted);
    assert_eq!(
        status.metadata().get("sgnav-problem-type").unwrap(),
        "urn:sgnav:problem:quota-exceeded"
    );
    // Closing one gives its place back once its actor has ended.
    let resp = http
        .delete(server.url(&format!("/v1/sessions/{}", ids[0])))
        .bearer_auth(LIMITED)
        .send()
        .await
        .unwrap();
    assert_eq!(resp.status(), 204);
    eventually("the closed session's place is free again", || async {
        server.get_json("/healthz").await["sessions"] == json!(4)
    })
    .await;
    eventually("a create fits the quota again", || async {
        create(&http, &server, LIMITED).await.status() == 201
    })
    .await;
    assert_eq!(create(&http, &server, LIMITED).await.status(), 429);
    server.stop().await.unwrap();
}

async fn frame(
    http: &reqwest::Client,
    server: &TestServer,
    key: &str,
    id: &str,
    seq: u64,
) -> reqwest::Response {
    http.post(server.url(&format!("/v1/sessions/{id}/frames")))
        .bearer_auth(key)
        .json(&frame_json(
            seq,
            &Robot::new([-2.2, -1.8], 0.0),
            &Room::simple(),
            &camera(),
        ))
        .send()
        .await
        .unwrap()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_key_over_its_frame_rate_is_told_when_to_come_back() {
    // One frame per 1000 s after a burst of two: the third frame is over the rate
    // however slowly the test runs.
    let server = TestServer::start(|c| {
        c.auth.keys = keys(Quota {
            frames_per_s: 0.001,
            frame_burst: 2,
            ..Quota::default()
        })
    })
    .await;
    let http = reqwest::Client::new();
    let limited: Value = create(&http, &server, LIMITED).await.json().await.unwrap();
    let limited = limited["session_id"].as_str().unwrap().to_string();
    let free: Value = create(&http, &server, FREE).await.json().await.unwrap();
    let free = free["session_id"].as_str().unwrap().to_string();
    for seq in 1..=2 {
        assert_eq!(
            frame(&http, &server, LIMITED, &limited, seq).await.status(),
            200
        );
    }
    let (status, retry, body) = problem(frame(&http, &server, LIMITED, &limited, 3).await).await;
    assert_eq!(status, 429, "{body}");
    assert_eq!(body["type"], "urn:sgnav:problem:quota-exceeded");
    let retry_s: u64 = retry.unwrap().parse().unwrap();
    assert!((900..=1000).contains(&retry_s), "Retry-After {retry_s}");
    // The refused frame was not taken: the session is still at seq 2.
    let info = http
        .get(server.url(&format!("/v1/sessions/{limited}")))
        .bearer_auth(LIMITED)
        .send()
        .await
        .unwrap()
        .json::<Value>()
        .await
        .unwrap();
    assert_eq!(info["last_seq"], 2);
    // The other key sends as fast as it likes.
    for seq in 1..=5 {
        assert_eq!(frame(&http, &server, FREE, &free, seq).await.status(), 200);
    }
    // gRPC shares the key's bucket.
    let mut grpc = NavigatorClient::connect(server.base.clone()).await.unwrap();
    let mut req = tonic::Request::new(pb::SubmitFrameRequest {
        session_id: limited.clone(),
        frame: Some(common::grpc_frame(
            3,
            &Robot::new([-2.2, -1.8], 0.0),
            &Room::simple(),
            &camera(),
        )),
    });
    req.metadata_mut().insert(
        "authorization",
        format!("Bearer {LIMITED}").parse().unwrap(),
    );
    let status = grpc.submit_frame(req).await.expect_err("over the rate");
    assert_eq!(status.code(), Code::ResourceExhausted);
    let retry: u64 = status
        .metadata()
        .get("retry-after")
        .unwrap()
        .to_str()
        .unwrap()
        .parse()
        .unwrap();
    assert!(retry >= 900, "{retry}");
    server.stop().await.unwrap();
}

/// Fires `n` creates at once and counts the answers by status.
async fn race_creates(server: &TestServer, key: Option<&'static str>, n: usize) -> (usize, usize) {
    let http = reqwest::Client::new();
    let answers = futures::future::join_all((0..n).map(|_| {
        let http = http.clone();
        let url = server.url("/v1/sessions");
        async move {
            let mut rb = http.post(url).json(&session_body("bed", "fbe"));
            if let Some(k) = key {
                rb = rb.bearer_auth(k);
            }
            rb.send().await.unwrap().status().as_u16()
        }
    }))
    .await;
    let created = answers.iter().filter(|&&s| s == 201).count();
    let refused = answers.iter().filter(|&&s| s == 429).count();
    assert_eq!(created + refused, n, "{answers:?}");
    (created, refused)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn session_limits_are_exact_under_concurrent_creates() {
    let server = TestServer::start(|c| c.session.max_sessions = 5).await;
    assert_eq!(race_creates(&server, None, 40).await, (5, 35));
    assert_eq!(server.get_json("/healthz").await["sessions"], 5);
    server.stop().await.unwrap();

    let server = TestServer::start(|c| {
        c.auth.keys = keys(Quota {
            max_sessions: 3,
            ..Quota::default()
        })
    })
    .await;
    assert_eq!(race_creates(&server, Some(LIMITED), 32).await, (3, 29));
    server.stop().await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_session_past_its_llm_budget_is_served_by_the_embedded_reasoner() {
    let llm = llm_stub::start().await;
    let llm_url = llm.base_url.clone();
    let server = TestServer::start(move |c| {
        c.auth.keys = keys(Quota {
            llm_questions_per_session: 3,
            ..Quota::default()
        });
        c.auth.metrics = sgnav::auth::MetricsAccess::Open;
        c.llm.endpoints = vec![common::stub_endpoint(llm_url)];
    })
    .await;
    let http = reqwest::Client::new();
    let mut body = session_body("bed", "sgnav");
    body["options"]["reasoner"] = json!("llm");
    body["options"]["sync_llm"] = json!(true);
    let open = |key: &'static str| {
        let http = http.clone();
        let url = server.url("/v1/sessions");
        let body = body.clone();
        async move {
            let v: Value = http
                .post(url)
                .bearer_auth(key)
                .json(&body)
                .send()
                .await
                .unwrap()
                .json()
                .await
                .unwrap();
            v["session_id"].as_str().unwrap().to_string()
        }
    };
    let limited = open(LIMITED).await;
    let free = open(FREE).await;
    for (key, id) in [(LIMITED, &limited), (FREE, &free)] {
        for seq in 1..=8 {
            let resp = frame(&http, &server, key, id, seq).await;
            assert_eq!(resp.status(), 200, "frames keep being served");
        }
    }
    let reasoning = |key: &'static str, id: String| {
        let http = http.clone();
        let url = server.url(&format!("/v1/sessions/{id}"));
        async move {
            let v: Value = http
                .get(url)
                .bearer_auth(key)
                .send()
                .await
                .unwrap()
                .json()
                .await
                .unwrap();
            v["reasoning"].clone()
        }
    };
    let limited = reasoning(LIMITED, limited).await;
    let free = reasoning(FREE, free).await;
    assert_eq!(limited["llm_questions"], 3, "{limited}");
    assert!(
        limited["llm_fallbacks"].as_u64().unwrap() > 0,
        "questions past the budget went to the embedded reasoner: {limited}"
    );
    assert!(
        free["llm_questions"].as_u64().unwrap() > 3,
        "the other key's session is not limited: {free}"
    );
    let text = server.get_text("/metrics").await;
    assert!(
        common::metric(&text, "sgnav_llm_fallbacks_total{reason=\"budget\"}").unwrap_or(0.0) > 0.0,
        "{text}"
    );
    server.stop().await.unwrap();
}
