//! The same contract over real gRPC (tonic client against the real server on the same
//! port as HTTP): unary calls, the bidirectional Navigate stream, error codes, health and
//! reflection.

// Test code: a failure should be loud, so unwrap, expect and panic are fine here.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

mod common;

use common::world::{Robot, Room};
use common::{TestServer, camera, grpc_create_request as create_request, grpc_frame as frame};
use sgnav::api::pb;
use sgnav::api::pb::navigator_client::NavigatorClient;
use tokio_stream::StreamExt;
use tonic::Code;
use tonic::transport::Channel;

async fn client(server: &TestServer) -> NavigatorClient<Channel> {
    NavigatorClient::connect(server.base.clone())
        .await
        .expect("grpc connect")
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn navigate_stream_finds_the_goal_and_reports_bad_frames_in_band() {
    let server = TestServer::start(|_| {}).await;
    let mut grpc = client(&server).await;
    let session = grpc
        .create_session(create_request("bed"))
        .await
        .expect("create")
        .into_inner();
    let id = session.session_id.clone();
    let (tx, rx) = tokio::sync::mpsc::channel::<pb::NavigateRequest>(4);
    let mut responses = grpc
        .navigate(tokio_stream::wrappers::ReceiverStream::new(rx))
        .await
        .expect("navigate")
        .into_inner();
    let room = Room::simple();
    let k = camera();
    let mut robot = Robot::new([-2.2, -1.8], 0.0);
    let mut modes = Vec::new();
    let mut collisions = 0;
    let mut seq = 0;
    // First a bad frame: zero quaternion. The stream answers with a problem and stays open.
    let mut bad = frame(1, &robot, &room, &k);
    if let Some(p) = bad.pose.as_mut() {
        p.orientation = vec![0.0; 4];
    }
    tx.send(pb::NavigateRequest {
        session_id: id.clone(),
        frame: Some(bad),
    })
    .await
    .expect("send");
    let first = responses.next().await.expect("response").expect("ok");
    match first.result {
        Some(pb::navigate_response::Result::Problem(p)) => {
            assert_eq!(p.status, 422);
            assert_eq!(p.r#type, "urn:sgnav:problem:invalid-input");
            assert_eq!(p.field.as_deref(), Some("pose.orientation"));
        }
        other => panic!("expected a problem, got {other:?}"),
    }
    let last = loop {
        seq += 1;
        tx.send(pb::NavigateRequest {
            session_id: id.clone(),
            frame: Some(frame(seq, &robot, &room, &k)),
        })
        .await
        .expect("send");
        let resp = responses.next().await.expect("response").expect("ok");
        assert_eq!(resp.seq, seq);
        let Some(pb::navigate_response::Result::Decision(d)) = resp.result else {
            panic!("expected a decision at seq {seq}");
        };
        if robot.apply(&d.action, &room) {
            collisions += 1;
        }
        modes.push(d.mode.clone());
        if d.mode == "done" || seq >= 300 {
            break d;
        }
    };
    drop(tx);
    assert!(
        responses.next().await.is_none(),
        "stream ends when the client closes"
    );
    assert_eq!(collisions, 0);
    assert!(modes.iter().any(|m| m == "approach"));
    assert_eq!(last.action, "stop");
    assert_eq!(
        last.target.as_ref().map(|t| t.kind.as_str()),
        Some("object")
    );
    assert!(room.footprint_distance_m(1, robot.xy) <= 1.0);
    let candidate = last.goal_candidate.expect("candidate");
    assert_eq!(candidate.label, "bed");

    let graph = grpc
        .get_graph(pb::GetGraphRequest {
            session_id: id.clone(),
            version: None,
        })
        .await
        .expect("graph")
        .into_inner();
    assert!(
        graph
            .nodes
            .iter()
            .any(|n| n.label == "bed" && n.kind == "object")
    );
    let map = grpc
        .get_map(pb::GetMapRequest {
            session_id: id.clone(),
            step: None,
        })
        .await
        .expect("map")
        .into_inner();
    assert_eq!(map.content_type, "image/png");
    assert_eq!(&map.data[1..4], b"PNG");
    assert!((map.cell_m - 0.05).abs() < 1e-9);
    server.stop().await.expect("clean stop");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn unary_calls_and_error_codes() {
    let server = TestServer::start(|_| {}).await;
    let mut grpc = client(&server).await;
    let created = grpc
        .create_session(create_request("chair"))
        .await
        .expect("create")
        .into_inner();
    assert_eq!(created.state, "active");
    assert_eq!(created.mode, "look_around");
    let id = created.session_id.clone();
    let room = Room::simple();
    let k = camera();
    let robot = Robot::new([-2.0, -1.5], 0.3);
    let d = grpc
        .submit_frame(pb::SubmitFrameRequest {
            session_id: id.clone(),
            frame: Some(frame(1, &robot, &room, &k)),
        })
        .await
        .expect("submit")
        .into_inner();
    assert_eq!(d.seq, 1);
    assert_eq!(d.action, "turn_left");
    assert_eq!(d.mode, "look_around");

    let got = grpc
        .get_session(pb::GetSessionRequest {
            session_id: id.clone(),
        })
        .await
        .expect("get")
        .into_inner();
    assert_eq!(got.frames, 1);
    assert_eq!(got.last_seq, Some(1));
    let list = grpc
        .list_sessions(pb::ListSessionsRequest {
            include_recent: false,
        })
        .await
        .expect("list")
        .into_inner();
    assert_eq!(list.sessions.len(), 1);

    // Stale seq: ABORTED with the problem type in metadata.
    let err = grpc
        .submit_frame(pb::SubmitFrameRequest {
            session_id: id.clone(),
            frame: Some(frame(0, &robot, &room, &k)),
        })
        .await
        .expect_err("stale");
    assert_eq!(err.code(), Code::Aborted);
    assert_eq!(
        err.metadata()
            .get("sgnav-problem-type")
            .and_then(|v| v.to_str().ok()),
        Some("urn:sgnav:problem:stale-sequence")
    );
    // NaN position: INVALID_ARGUMENT naming the field.
    let mut bad = frame(2, &robot, &room, &k);
    if let Some(p) = bad.pose.as_mut() {
        p.position[1] = f64::NAN;
    }
    let err = grpc
        .submit_frame(pb::SubmitFrameRequest {
            session_id: id.clone(),
            frame: Some(bad),
        })
        .await
        .expect_err("nan");
    assert_eq!(err.code(), Code::InvalidArgument);
    assert!(
        err.metadata()
            .get("sgnav-problem-field")
            .and_then(|v| v.to_str().ok())
            .unwrap_or("")
            .starts_with("pose.position"),
        "{err:?}"
    );
    // A reasoner this build cannot run: UNIMPLEMENTED.
    let mut req = create_request("chair");
    req.options = Some(pb::SessionOptions {
        reasoner: Some("llm".to_string()),
        ..Default::default()
    });
    assert_eq!(
        grpc.create_session(req).await.expect_err("llm").code(),
        Code::Unimplemented
    );
    // Unknown session: NOT_FOUND.
    let err = grpc
        .get_session(pb::GetSessionRequest {
            session_id: "nope".to_string(),
        })
        .await
        .expect_err("unknown");
    assert_eq!(err.code(), Code::NotFound);

    grpc.delete_session(pb::DeleteSessionRequest {
        session_id: id.clone(),
    })
    .await
    .expect("delete");
    let err = grpc
        .submit_frame(pb::SubmitFrameRequest {
            session_id: id,
            frame: Some(frame(3, &robot, &room, &k)),
        })
        .await
        .expect_err("deleted");
    assert_eq!(err.code(), Code::NotFound);
    server.stop().await.expect("clean stop");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn health_and_reflection_are_served() {
    let server = TestServer::start(|_| {}).await;
    let channel = Channel::from_shared(server.base.clone())
        .expect("uri")
        .connect()
        .await
        .expect("connect");
    let mut health = tonic_health::pb::health_client::HealthClient::new(channel.clone());
    let status = health
        .check(tonic_health::pb::HealthCheckRequest {
            service: "sgnav.v1.Navigator".to_string(),
        })
        .await
        .expect("health")
        .into_inner();
    assert_eq!(
        status.status,
        tonic_health::pb::health_check_response::ServingStatus::Serving as i32
    );

    use tonic_reflection::pb::v1::server_reflection_client::ServerReflectionClient;
    use tonic_reflection::pb::v1::server_reflection_request::MessageRequest;
    use tonic_reflection::pb::v1::server_reflection_response::MessageResponse;
    let mut reflection = ServerReflectionClient::new(channel);
    let req = tonic_reflection::pb::v1::ServerReflectionRequest {
        host: String::new(),
        message_request: Some(MessageRequest::ListServices(String::new())),
    };
    let mut stream = reflection
        .server_reflection_info(tokio_stream::once(req))
        .await
        .expect("reflection")
        .into_inner();
    let resp = stream.next().await.expect("one answer").expect("ok");
    let Some(MessageResponse::ListServicesResponse(list)) = resp.message_response else {
        panic!("expected a service list");
    };
    let names: Vec<String> = list.service.into_iter().map(|s| s.name).collect();
    assert!(
        names.contains(&"sgnav.v1.Navigator".to_string()),
        "{names:?}"
    );
    assert!(
        names.contains(&"grpc.health.v1.Health".to_string()),
        "{names:?}"
    );

    // HTTP answers on the very same port.
    let health_http = reqwest::get(server.url("/healthz")).await.expect("http");
    assert_eq!(health_http.status(), 200);
    server.stop().await.expect("clean stop");
}
