//! Goal verification through the public API, with a scripted robot in the synthetic room
//! and the embedded reasoner (no LLM server), for `sgnav` (re-perception) and
//! `sgnav-no-rp` (sightings and misses):
//!
//! - a goal label put on a non-goal object for the first three frames that see it, and
//!   never again while it stays in view, is not accepted (it is rejected, cause
//!   `verification`);
//! - a real goal, seen whenever it is in view, is accepted before N_max evidence frames;
//! - a real goal that was rejected (its label dropped out for a while) is re-opened once it
//!   is seen clearly again, and the run ends at it.
//!
//! The robot moves by the service's own decisions, so these runs exercise the whole loop:
//! detections → graph → candidate → evidence → decision.

// Test code: a failure should be loud, so unwrap, expect and panic are fine here.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

mod common;

use common::world::{Box3, Robot, Room};
use common::{TestServer, b64, bed_session_body, camera, open_session};
use serde_json::{Value, json};

const MAX_STEPS: u64 = 150;
/// N_max (`navigation.max_verify_observations`) as configured by default.
const N_MAX: f64 = 10.0;

/// How the scripted detector labels one box in one frame: its label, a replacement, or
/// nothing (the box is in view but not detected).
type Labeler<'a> = dyn FnMut(&Box3, &Value) -> Option<String> + 'a;

/// The simple room with the bed replaced by a cabinet of about its height.
fn room_with_cabinet() -> Room {
    let mut room = Room::simple();
    room.boxes[1] = Box3 {
        label: "cabinet".into(),
        min: [2.0, 0.9, 0.0],
        max: [2.8, 1.7, 0.9],
    };
    room
}

/// Drives a `policy` session toward "a bed" in `room`, labelling boxes by `label`, which
/// also sees the previous decision (so a script can react to a rejection).
async fn run(policy: &str, room: &Room, label: &mut Labeler<'_>) -> Vec<Value> {
    let server = TestServer::start(|_| {}).await;
    let client = reqwest::Client::new();
    let info = open_session(&client, &server, &bed_session_body(policy, MAX_STEPS)).await;
    let id = info["session_id"].as_str().expect("session_id").to_string();
    let k = camera();
    let mut robot = Robot::new([-2.2, -1.8], 0.6);
    let mut decisions: Vec<Value> = Vec::new();
    for seq in 1..=MAX_STEPS {
        let pose = robot.pose();
        let view = room.render(&k, &pose);
        let previous = decisions.last().cloned().unwrap_or(Value::Null);
        let mut dets = Vec::new();
        for (i, b) in room.boxes.iter().enumerate() {
            let mask: Vec<bool> = view.instance.iter().map(|&x| x == i as u32 + 1).collect();
            if mask.iter().filter(|&&m| m).count() < 30 {
                continue;
            }
            if let Some(l) = label(b, &previous) {
                let rle = sgnav_codec::encode_rle(&mask, k.height, k.width);
                dets.push(json!({"label": l, "score": 0.9, "mask": {"size": rle.size, "counts": rle.counts}}));
            }
        }
        let png = sgnav_codec::encode_png16_mm(&view.depth_m, k.width, k.height).expect("png");
        let p = pose.position();
        let resp = client
            .post(server.url(&format!("/v1/sessions/{id}/frames")))
            .json(&json!({
                "seq": seq,
                "timestamp_s": seq as f64 * 0.1,
                "pose": {"position": [p.x, p.y, p.z], "orientation": pose.orientation_xyzw()},
                "depth": {"encoding": "png16_mm", "data": b64(&png)},
                "detections": dets,
            }))
            .send()
            .await
            .expect("post frame");
        assert_eq!(resp.status(), 200);
        let d: Value = resp.json().await.expect("decision");
        robot.apply(d["action"].as_str().unwrap_or(""), room);
        let done = d["mode"] == "done";
        decisions.push(d);
        if done {
            break;
        }
    }
    server.stop().await.expect("clean stop");
    decisions
}

fn summary(d: &Value) -> &str {
    d["explanation"]["summary"].as_str().unwrap_or("")
}

fn found(decisions: &[Value]) -> Option<&Value> {
    decisions
        .iter()
        .find(|d| d["mode"] == "done" && summary(d).starts_with("found"))
}

/// Index of the first decision that rejects a bed, with its cause.
fn first_rejection(decisions: &[Value]) -> Option<(usize, String)> {
    decisions.iter().enumerate().find_map(|(i, d)| {
        d["goal_rejections"]
            .as_array()?
            .iter()
            .find(|r| r["label"] == "bed")
            .map(|r| (i, r["cause"].as_str().unwrap_or("").to_string()))
    })
}

/// Labels the first `n` frames that detect `target` as "bed", then leaves it undetected.
fn brief_bed(target: &'static str, n: usize) -> impl FnMut(&Box3, &Value) -> Option<String> {
    let mut shown = 0;
    move |b, _| {
        if b.label != target {
            return Some(b.label.clone());
        }
        shown += 1;
        (shown <= n).then(|| "bed".to_string())
    }
}

async fn a_brief_goal_label_on_another_object_is_not_accepted(policy: &str) {
    let room = room_with_cabinet();
    let decisions = run(policy, &room, &mut brief_bed("cabinet", 3)).await;
    assert!(
        decisions.iter().any(|d| d.get("goal_candidate").is_some()),
        "{policy}: the cabinet became a bed candidate"
    );
    assert!(
        found(&decisions).is_none(),
        "{policy}: stopped at the cabinet: {:?}",
        found(&decisions)
    );
    let (at, cause) = first_rejection(&decisions).expect("the candidate is rejected");
    assert_eq!(cause, "verification", "{policy}");
    // Frames that should have shown it and did not count against it: its credibility (Σ S
    // for `sgnav`) falls, or (without re-perception) the misses in a row reject it.
    if policy == "sgnav" {
        let credibility: Vec<f64> = decisions[..at]
            .iter()
            .filter_map(|d| d.get("goal_candidate")?["credibility"].as_f64())
            .collect();
        assert!(
            credibility.windows(2).any(|w| w[1] < w[0] - 1e-9),
            "misses lower the credibility: {credibility:?}"
        );
    } else {
        let reason = decisions[at]["goal_rejections"][0]["reason"]
            .as_str()
            .unwrap_or("");
        assert!(reason.contains("should be visible"), "{reason}");
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn sgnav_does_not_accept_a_brief_goal_label() {
    a_brief_goal_label_on_another_object_is_not_accepted("sgnav").await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn sgnav_no_rp_does_not_accept_a_brief_goal_label() {
    a_brief_goal_label_on_another_object_is_not_accepted("sgnav-no-rp").await;
}

async fn a_real_goal_is_accepted_within_n_max(policy: &str) {
    let room = Room::simple();
    let decisions = run(policy, &room, &mut |b: &Box3, _: &Value| {
        Some(b.label.clone())
    })
    .await;
    let stop = found(&decisions).expect("stopped at the bed");
    assert!(summary(stop).contains("bed"), "{stop}");
    if let Some((i, _)) = first_rejection(&decisions) {
        panic!(
            "{policy}: the bed was rejected: {}\n{}",
            decisions[i]["goal_rejections"], decisions[i]["goal_candidate"]
        );
    }
    // The first decision that believes the bed does so before N_max evidence frames.
    let believed = decisions
        .iter()
        .filter_map(|d| d.get("goal_candidate"))
        .find(|c| c["credibility"].as_f64() >= c["threshold"].as_f64())
        .expect("the bed is believed");
    assert!(
        believed["observations"].as_f64().unwrap_or(f64::MAX) <= N_MAX,
        "{believed}"
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn sgnav_accepts_a_real_goal_within_n_max() {
    a_real_goal_is_accepted_within_n_max("sgnav").await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn sgnav_no_rp_accepts_a_real_goal_within_n_max() {
    a_real_goal_is_accepted_within_n_max("sgnav-no-rp").await;
}

async fn a_rejected_goal_seen_clearly_again_is_reopened(policy: &str) {
    let room = Room::simple();
    // The bed is detected on its first three frames, then not at all until the service
    // rejects it; from the next frame on it is detected whenever it is in view.
    let mut shown = 0;
    let mut rejected = false;
    let mut label = move |b: &Box3, previous: &Value| {
        if b.label != "bed" {
            return Some(b.label.clone());
        }
        rejected |= previous["goal_rejections"]
            .as_array()
            .is_some_and(|r| r.iter().any(|r| r["label"] == "bed"));
        shown += 1;
        (shown <= 3 || rejected).then(|| "bed".to_string())
    };
    let decisions = run(policy, &room, &mut label).await;
    let (at, cause) = first_rejection(&decisions).expect("the bed is rejected first");
    assert_eq!(cause, "verification", "{policy}");
    let stop = found(&decisions).expect("re-opened and stopped at the bed");
    let stop_at = decisions
        .iter()
        .position(|d| std::ptr::eq(d, stop))
        .unwrap_or(0);
    assert!(stop_at > at, "{policy}: the stop comes after the rejection");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn sgnav_reopens_a_rejected_goal_seen_clearly() {
    a_rejected_goal_seen_clearly_again_is_reopened("sgnav").await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn sgnav_no_rp_reopens_a_rejected_goal_seen_clearly() {
    a_rejected_goal_seen_clearly_again_is_reopened("sgnav-no-rp").await;
}
