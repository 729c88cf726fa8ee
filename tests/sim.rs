//! The simulator end to end: `sgnav sim --suite smoke` through the public API (HTTP and
//! gRPC), reproducibility of results.json, the scene-file path, and policy rejection.
//! Needs the ProcTHOR metadata that `scripts/fetch_scenes.sh` downloads (the test command
//! runs it first).

// Test code: a failure should be loud, so unwrap, expect and panic are fine here.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::Command;

fn metadata() -> PathBuf {
    let p =
        Path::new(env!("CARGO_MANIFEST_DIR")).join(sgnav_sim::runner::DEFAULT_PROCTHOR_METADATA);
    assert!(
        p.exists(),
        "{} is missing: run `bash scripts/fetch_scenes.sh`",
        p.display()
    );
    p
}

fn out_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("sgnav-test-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

fn sgnav(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_sgnav"))
        .args(args)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .expect("run sgnav")
}

fn run_smoke(name: &str, extra: &[&str]) -> (PathBuf, Value) {
    let out = out_dir(name);
    let procthor = metadata();
    let cache = out_dir(&format!("{name}-cache"));
    let mut args = vec![
        "sim",
        "--suite",
        "smoke",
        "--quiet",
        "--out",
        out.to_str().expect("utf-8 path"),
        "--procthor",
        procthor.to_str().expect("utf-8 path"),
        "--cache-dir",
        cache.to_str().expect("utf-8 path"),
    ];
    args.extend_from_slice(extra);
    let o = sgnav(&args);
    assert!(
        o.status.success(),
        "sgnav sim failed: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    let results: Value =
        serde_json::from_slice(&std::fs::read(out.join("results.json")).expect("results.json"))
            .expect("json");
    (out, results)
}

#[test]
fn smoke_suite_runs_and_reports() {
    let (out, r) = run_smoke("smoke", &["--policies", "fbe,random-frontier,oracle"]);
    let aggs = r["aggregates"].as_array().expect("aggregates");
    assert_eq!(aggs.len(), 3);
    for a in aggs {
        assert_eq!(a["episodes"], 4, "{a}");
        for k in ["sr", "spl", "soft_spl"] {
            let v = a[k].as_f64().expect(k);
            assert!((0.0..=1.0).contains(&v), "{k} = {v}");
        }
        assert_eq!(a["service_errors"], 0, "{a}");
        assert_eq!(
            a["collisions"], 0,
            "the service never drove into an obstacle: {a}"
        );
    }
    // Planning with the true goal reaches every smoke goal.
    let oracle = aggs
        .iter()
        .find(|a| a["policy"] == "oracle")
        .expect("oracle");
    assert_eq!(oracle["sr"], 1.0, "{oracle}");
    let episodes = r["episodes"].as_array().expect("episodes");
    assert_eq!(episodes.len(), 12);
    for e in episodes {
        let d = e["optimal_m"].as_f64().expect("optimal");
        assert!((1.0..=30.0).contains(&d), "{e}");
        assert!(
            ["chair", "bed", "plant", "toilet", "tv", "sofa"]
                .contains(&e["goal"].as_str().unwrap_or(""))
        );
    }
    assert_eq!(r["config"]["detector"]["false_positive_rate"], 0.05);
    let md = std::fs::read_to_string(out.join("summary.md")).expect("summary");
    assert!(md.contains("| fbe | 4 |"), "{md}");
    let svg = std::fs::read_to_string(out.join("sr_by_category.svg")).expect("svg");
    assert!(svg.starts_with("<svg"));
    let maps = std::fs::read_dir(out.join("maps")).expect("maps").count();
    assert!(maps >= 3, "{maps} episode maps");
}

#[test]
fn same_seed_same_results_over_http_and_grpc() {
    let (out_a, a) = run_smoke(
        "det-a",
        &["--policies", "fbe", "--seed", "5", "--save-maps", "house"],
    );
    let (out_b, b) = run_smoke(
        "det-b",
        &[
            "--policies",
            "fbe",
            "--seed",
            "5",
            "--concurrency",
            "1",
            "--save-maps",
            "house",
        ],
    );
    let (_, c) = run_smoke(
        "det-c",
        &["--policies", "fbe", "--seed", "5", "--transport", "grpc"],
    );
    assert_eq!(a["aggregates"], b["aggregates"]);
    assert_eq!(
        a["episodes"], b["episodes"],
        "concurrency does not change results"
    );
    assert_eq!(
        a["aggregates"], c["aggregates"],
        "transport does not change results"
    );
    assert_eq!(
        serde_json::to_string(&a["aggregates"]).expect("json"),
        serde_json::to_string(&b["aggregates"]).expect("json")
    );
    // The decision traces of saved episodes: one line per frame sent, the last one the
    // stop when the episode ended with one, the same at any concurrency.
    let traces = |out: &PathBuf| -> std::collections::BTreeMap<String, String> {
        std::fs::read_dir(out.join("traces"))
            .expect("traces")
            .map(|e| {
                let path = e.expect("entry").path();
                let name = path
                    .file_name()
                    .expect("name")
                    .to_string_lossy()
                    .into_owned();
                (name, std::fs::read_to_string(&path).expect("trace"))
            })
            .collect()
    };
    let (ta, tb) = (traces(&out_a), traces(&out_b));
    assert_eq!(ta, tb, "concurrency does not change the traces");
    let episodes = a["episodes"].as_array().expect("episodes");
    assert_eq!(ta.len(), episodes.len());
    for e in episodes {
        let name = format!("fbe_{}.jsonl", e["id"].as_str().expect("id"));
        let lines: Vec<Value> = ta[&name]
            .lines()
            .map(|l| serde_json::from_str(l).expect("a JSON line"))
            .collect();
        assert_eq!(Some(lines.len() as u64), e["steps"].as_u64(), "{name}");
        let last = lines.last().expect("a frame");
        assert_eq!(
            last["action"] == "stop",
            e["stop_called"] == true,
            "{name}: {last}"
        );
        assert_eq!(lines[0]["xy_m"], e["start_xy_m"], "{name}");
    }
    // One episode played on its own is the episode of the full run.
    let last = episodes.last().expect("an episode");
    let id = last["id"].as_str().expect("id");
    let (_, e) = run_smoke(
        "det-e",
        &["--policies", "fbe", "--seed", "5", "--episode-prefix", id],
    );
    assert_eq!(e["episodes"].as_array().map(Vec::len), Some(1));
    assert_eq!(&e["episodes"][0], last, "the same episode, played alone");
    assert_eq!(e["config"]["episode_prefix"], id);
    let (_, d) = run_smoke("det-d", &["--policies", "fbe", "--seed", "6"]);
    assert_ne!(
        a["episodes"], d["episodes"],
        "another seed draws other episodes"
    );
}

#[test]
fn exported_scenes_load_back_and_give_the_same_episodes() {
    let scenes = out_dir("scenes").with_extension("json");
    let (_, a) = run_smoke(
        "export",
        &[
            "--policies",
            "oracle",
            "--export-scenes",
            scenes.to_str().expect("utf-8"),
        ],
    );
    let (_, b) = run_smoke(
        "import",
        &[
            "--policies",
            "oracle",
            "--scenes",
            scenes.to_str().expect("utf-8"),
        ],
    );
    assert_eq!(a["episodes"], b["episodes"]);
    let file: Value =
        serde_json::from_slice(&std::fs::read(&scenes).expect("scene file")).expect("json");
    assert_eq!(file["version"], 1);
    assert_eq!(file["houses"].as_array().map(Vec::len), Some(2));
}

#[test]
fn unknown_policies_are_refused_with_a_clear_message() {
    let o = sgnav(&[
        "sim",
        "--suite",
        "smoke",
        "--policies",
        "fbe,astar",
        "--quiet",
        "--out",
        out_dir("refused").to_str().expect("utf-8"),
    ]);
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("unknown policy \"astar\""), "{err}");
}

#[test]
fn graph_eval_scores_the_service_graph_against_ground_truth() {
    let out = out_dir("graph-eval");
    let procthor = metadata();
    let cache = out_dir("graph-eval-cache");
    let o = sgnav(&[
        "sim",
        "--suite",
        "smoke",
        "--graph-eval",
        "--quiet",
        "--max-steps",
        "150",
        "--out",
        out.to_str().expect("utf-8"),
        "--procthor",
        procthor.to_str().expect("utf-8"),
        "--cache-dir",
        cache.to_str().expect("utf-8"),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let r: Value = serde_json::from_slice(
        &std::fs::read(out.join("graph_eval.json")).expect("graph_eval.json"),
    )
    .expect("json");
    let houses = r["houses"].as_array().expect("houses");
    assert_eq!(houses.len(), 2);
    for h in houses {
        assert!(h["object_nodes"].as_u64().unwrap_or(0) > 0, "{h}");
        assert!(h["gt_objects"].as_u64().unwrap_or(0) > 0, "{h}");
    }
    // Nodes sit on real objects and most carry the right label.
    assert_eq!(r["placement_precision"], 1.0, "{r}");
    assert!(r["precision"].as_f64().unwrap_or(0.0) > 0.5, "{r}");
    assert!(r["recall"].as_f64().unwrap_or(0.0) > 0.1, "{r}");
}
