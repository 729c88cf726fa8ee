//! The decision history and the recent-sessions window through the public API: paged
//! `GET /v1/sessions/{id}/decisions`, `GET .../graph?version=` (the graph as it was), and a
//! closed session staying readable (its decisions, final state and outcome, graph and map,
//! and the listing with `include_recent=true`) while `GET /v1/sessions/{id}` says 404; the
//! same history over gRPC (`ListDecisions`, `GetGraph` with a version, `ListSessions` with
//! `include_recent`).

// Test code: a failure should be loud, so unwrap, expect and panic are fine here.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

mod common;

use common::world::{Robot, Room};
use common::{TestServer, create_session, drive};
use serde_json::Value;
use sgnav::api::pb;
use sgnav::api::pb::navigator_client::NavigatorClient;
use sgnav_client::convert::decision_page_from_pb;
use sgnav_client::wire::{DecisionPage, SceneGraph, SessionList, SessionOutcome, SessionState};

async fn get(client: &reqwest::Client, server: &TestServer, path: &str) -> (u16, Value) {
    let resp = client.get(server.url(path)).send().await.expect("get");
    let status = resp.status().as_u16();
    (status, resp.json().await.unwrap_or(Value::Null))
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn decisions_and_graph_versions_outlive_the_session() {
    let server = TestServer::start(|c| {
        c.history.map_snapshots = 4;
    })
    .await;
    let client = reqwest::Client::new();
    let id = create_session(&client, &server, "bed", "fbe").await;
    let run = drive(
        &server,
        &id,
        &Room::simple(),
        Robot::new([-2.2, -1.8], 0.0),
        300,
    )
    .await;
    let n = run.decisions.len();
    assert!(n >= 10, "a run of some length: {n}");
    assert_eq!(
        run.decisions.last().map(|d| d["mode"].clone()),
        Some("done".into())
    );

    // Paged in seq order, each page continuing where the last stopped.
    let mut seqs = Vec::new();
    let mut after: Option<u64> = None;
    let mut versions = Vec::new();
    loop {
        let q = after.map_or(String::new(), |a| format!("&after_seq={a}"));
        let (status, body) = get(
            &client,
            &server,
            &format!("/v1/sessions/{id}/decisions?limit=4{q}"),
        )
        .await;
        assert_eq!(status, 200, "{body}");
        let page: DecisionPage = serde_json::from_value(body).expect("DecisionPage");
        assert!(page.decisions.len() <= 4);
        assert_eq!(page.session.session_id, id);
        assert_eq!(page.dropped, 0);
        for r in &page.decisions {
            seqs.push(r.decision.seq);
            versions.push(r.graph_version);
        }
        match page.next_after_seq {
            Some(next) => after = Some(next),
            None => break,
        }
    }
    assert_eq!(
        seqs,
        (1..=n as u64).collect::<Vec<_>>(),
        "every decision, once, in order"
    );
    assert!(
        versions.windows(2).all(|w| w[0] <= w[1]),
        "graph versions never go back"
    );
    let decided: Vec<Value> = run.decisions.clone();
    let (_, first) = get(
        &client,
        &server,
        &format!("/v1/sessions/{id}/decisions?limit=1"),
    )
    .await;
    assert_eq!(
        first["decisions"][0]["decision"], decided[0],
        "the kept decision is the one answered"
    );

    // The graph as it was: at or before the asked version, and the newest equals the live one.
    let live: SceneGraph = serde_json::from_value(
        get(&client, &server, &format!("/v1/sessions/{id}/graph"))
            .await
            .1,
    )
    .expect("graph");
    let newest = *versions.last().expect("versions");
    assert_eq!(live.version, newest);
    let (status, at) = get(
        &client,
        &server,
        &format!("/v1/sessions/{id}/graph?version={newest}"),
    )
    .await;
    assert_eq!(status, 200);
    let at: SceneGraph = serde_json::from_value(at).expect("graph");
    let ids = |g: &SceneGraph| g.nodes.iter().map(|n| n.id.clone()).collect::<Vec<_>>();
    assert_eq!((at.version, ids(&at)), (live.version, ids(&live)));
    let early = versions[versions.len() / 3];
    let (status, body) = get(
        &client,
        &server,
        &format!("/v1/sessions/{id}/graph?version={early}"),
    )
    .await;
    assert_eq!(status, 200, "{body}");
    let old: SceneGraph = serde_json::from_value(body).expect("graph");
    assert!(old.version <= early, "{} <= {early}", old.version);
    assert!(old.nodes.len() <= live.nodes.len());

    // Where the agent was for each decision: the first frame's pose, as sent.
    let start = &first["decisions"][0];
    let pos = start["position"].as_array().expect("position");
    assert_eq!(pos.len(), 3, "{start}");
    let xy = [pos[0].as_f64().unwrap(), pos[1].as_f64().unwrap()];
    assert!(
        (xy[0] + 2.2).abs() < 1e-3 && (xy[1] + 1.8).abs() < 1e-3,
        "the robot started at (-2.2, -1.8): {xy:?}"
    );
    assert!(
        start["heading_rad"].as_f64().unwrap().abs() < 1e-3,
        "{start}"
    );

    // The map as it was: a snapshot at or before the step asked, bounded in number.
    let map_at = |step: &str| {
        let client = client.clone();
        let url = server.url(&format!("/v1/sessions/{id}/map.png?step={step}"));
        async move { client.get(url).send().await.expect("map") }
    };
    let first_map = map_at("1").await;
    assert_eq!(first_map.status(), 200);
    assert_eq!(first_map.headers()["content-type"], "image/png");
    assert_eq!(first_map.headers()["x-sgnav-map-step"], "1");
    let last_step = n as u64;
    let mut snapshot_steps = std::collections::BTreeSet::new();
    for step in 1..=last_step {
        let resp = map_at(&step.to_string()).await;
        assert_eq!(resp.status(), 200, "map of step {step}");
        let at: u64 = resp.headers()["x-sgnav-map-step"]
            .to_str()
            .unwrap()
            .parse()
            .unwrap();
        assert!(at <= step, "the snapshot for step {step} is of step {at}");
        snapshot_steps.insert(at);
    }
    assert!(
        snapshot_steps.len() <= 4 && snapshot_steps.contains(&1),
        "history.map_snapshots = 4 bounds them and the first is kept: {snapshot_steps:?}"
    );
    assert!(
        snapshot_steps.last().is_some_and(|&s| s > last_step / 2),
        "they span the run: {snapshot_steps:?} of {last_step} steps"
    );
    let resp = map_at("0").await;
    assert_eq!(resp.status(), 404);
    let p: Value = resp.json().await.expect("problem");
    assert_eq!(p["type"], "urn:sgnav:problem:snapshot-gone", "{p}");
    let resp = map_at("x").await;
    assert_eq!(resp.status(), 400);
    let p: Value = resp.json().await.expect("problem");
    assert_eq!(p["field"], "query.step", "{p}");

    // Bad queries are problems naming the parameter.
    let (status, p) = get(
        &client,
        &server,
        &format!("/v1/sessions/{id}/decisions?limit=0"),
    )
    .await;
    assert_eq!((status, p["field"].as_str()), (400, Some("query.limit")));
    let (status, p) = get(
        &client,
        &server,
        &format!("/v1/sessions/{id}/graph?version=x"),
    )
    .await;
    assert_eq!((status, p["field"].as_str()), (400, Some("query.version")));
    let (status, _) = get(&client, &server, "/v1/sessions/nope/decisions").await;
    assert_eq!(status, 404);

    // Closed: gone from the live API, still readable from the history.
    let resp = client
        .delete(server.url(&format!("/v1/sessions/{id}")))
        .send()
        .await
        .expect("delete");
    assert_eq!(resp.status(), 204);
    common::eventually("the deleted session to leave the live list", || async {
        let list: SessionList =
            serde_json::from_value(server.get_json("/v1/sessions").await).expect("list");
        list.sessions.iter().all(|s| s.session_id != id)
    })
    .await;
    let (status, _) = get(&client, &server, &format!("/v1/sessions/{id}")).await;
    assert_eq!(status, 404, "GET /v1/sessions/{{id}} is for live sessions");
    let (status, body) = get(
        &client,
        &server,
        &format!("/v1/sessions/{id}/decisions?limit=1000"),
    )
    .await;
    assert_eq!(status, 200, "{body}");
    let page: DecisionPage = serde_json::from_value(body).expect("page");
    assert_eq!(page.decisions.len(), n);
    assert_eq!(page.session.state, SessionState::Closed);
    assert_eq!(page.session.outcome, SessionOutcome::Found);
    assert_eq!(page.session.close_reason.as_deref(), Some("deleted"));
    assert!(page.session.closed_at_s.is_some());
    let list: SessionList =
        serde_json::from_value(server.get_json("/v1/sessions?include_recent=true").await)
            .expect("list");
    let recent = list
        .sessions
        .iter()
        .find(|s| s.session_id == id)
        .expect("listed as recent");
    assert_eq!(recent.outcome, SessionOutcome::Found);
    let (status, g) = get(&client, &server, &format!("/v1/sessions/{id}/graph")).await;
    assert_eq!(status, 200);
    let closed: SceneGraph = serde_json::from_value(g).expect("graph");
    assert_eq!((closed.version, ids(&closed)), (live.version, ids(&live)));
    let map = client
        .get(server.url(&format!("/v1/sessions/{id}/map.png")))
        .send()
        .await
        .expect("map");
    assert_eq!(map.status(), 200);
    assert!(map.headers().contains_key("x-sgnav-cell-m"));
    assert!(map.bytes().await.expect("png").starts_with(b"\x89PNG"));

    // The same over gRPC.
    let mut grpc = NavigatorClient::connect(server.base.clone())
        .await
        .expect("grpc connect");
    let resp = grpc
        .list_decisions(pb::ListDecisionsRequest {
            session_id: id.clone(),
            after_seq: Some(2),
            limit: Some(3),
        })
        .await
        .expect("ListDecisions")
        .into_inner();
    let page = decision_page_from_pb(resp).expect("page");
    assert_eq!(
        page.decisions
            .iter()
            .map(|r| r.decision.seq)
            .collect::<Vec<_>>(),
        [3, 4, 5]
    );
    assert_eq!(page.next_after_seq, Some(5));
    assert_eq!(page.session.outcome, SessionOutcome::Found);
    let bad = grpc
        .list_decisions(pb::ListDecisionsRequest {
            session_id: id.clone(),
            after_seq: None,
            limit: Some(0),
        })
        .await
        .expect_err("limit 0");
    assert_eq!(bad.code(), tonic::Code::InvalidArgument);
    let g = grpc
        .get_graph(pb::GetGraphRequest {
            session_id: id.clone(),
            version: Some(early),
        })
        .await
        .expect("GetGraph at a version")
        .into_inner();
    assert_eq!(g.version, old.version);
    let all = grpc
        .list_sessions(pb::ListSessionsRequest {
            include_recent: true,
        })
        .await
        .expect("ListSessions")
        .into_inner();
    assert!(
        all.sessions
            .iter()
            .any(|s| s.session_id == id && s.outcome == "found")
    );
    let live_only = grpc
        .list_sessions(pb::ListSessionsRequest {
            include_recent: false,
        })
        .await
        .expect("ListSessions")
        .into_inner();
    assert!(live_only.sessions.iter().all(|s| s.session_id != id));
    server.stop().await.expect("clean stop");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_recent_window_is_bounded() {
    let server = TestServer::start(|c| {
        c.history.recent_sessions = 1;
    })
    .await;
    let client = reqwest::Client::new();
    let mut ids = Vec::new();
    for _ in 0..2 {
        let id = create_session(&client, &server, "bed", "fbe").await;
        drive(
            &server,
            &id,
            &Room::simple(),
            Robot::new([-2.2, -1.8], 0.0),
            2,
        )
        .await;
        let resp = client
            .delete(server.url(&format!("/v1/sessions/{id}")))
            .send()
            .await
            .expect("delete");
        assert_eq!(resp.status(), 204);
        let probe = id.clone();
        common::eventually("the closed session in the history", || {
            let (client, server, probe) = (&client, &server, probe.clone());
            async move {
                let (_, body) =
                    get(client, server, &format!("/v1/sessions/{probe}/decisions")).await;
                body["session"]["close_reason"] == "deleted"
            }
        })
        .await;
        ids.push(id);
    }
    let (status, _) = get(
        &client,
        &server,
        &format!("/v1/sessions/{}/decisions", ids[0]),
    )
    .await;
    assert_eq!(status, 404, "the older closed session was evicted");
    let (status, body) = get(
        &client,
        &server,
        &format!("/v1/sessions/{}/decisions", ids[1]),
    )
    .await;
    assert_eq!(status, 200, "{body}");
    let list: SessionList =
        serde_json::from_value(server.get_json("/v1/sessions?include_recent=true").await)
            .expect("list");
    assert_eq!(
        list.sessions
            .iter()
            .map(|s| s.session_id.clone())
            .collect::<Vec<_>>(),
        [ids[1].clone()]
    );
    server.stop().await.expect("clean stop");
}
