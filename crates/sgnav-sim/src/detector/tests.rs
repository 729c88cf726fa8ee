//! Tests of `detector`.

use super::config::LookAlikeFile;
use super::*;
use crate::scene::{Room, SceneObject};

fn house(objects: &[(u32, &str)]) -> House {
    House {
        id: "h".into(),
        rooms: vec![Room {
            id: "r".into(),
            room_type: "living_room".into(),
            floor_polygon_m: vec![[0.0, 0.0], [5.0, 0.0], [5.0, 5.0]],
        }],
        walls: vec![],
        objects: objects
            .iter()
            .map(|&(id, category)| SceneObject {
                id,
                category: category.into(),
                center_m: [1.0, 1.0, 0.5],
                half_extents_m: [0.5; 3],
                yaw_rad: 0.0,
            })
            .collect(),
    }
}

/// A 160x120 view with rectangles `(id, u0, v0, u1, v1, depth)` painted in.
fn view(rects: &[(u32, u32, u32, u32, u32, f32)]) -> RenderedView {
    let (w, h) = (160u32, 120u32);
    let mut v = RenderedView {
        width: w,
        height: h,
        depth_m: vec![5.0; (w * h) as usize],
        instance: vec![0; (w * h) as usize],
    };
    for &(id, u0, v0, u1, v1, d) in rects {
        for y in v0..v1 {
            for x in u0..u1 {
                v.instance[(y * w + x) as usize] = id;
                v.depth_m[(y * w + x) as usize] = d;
            }
        }
    }
    v
}

fn quiet() -> DetectorConfig {
    DetectorConfig {
        false_positive_rate: 0.0,
        confusion_rate: 0.0,
        ..DetectorConfig::default()
    }
}

#[test]
fn same_seed_and_step_same_output_in_any_order() {
    let h = house(&[(1, "sofa"), (2, "chair"), (3, "tv")]);
    let v = view(&[
        (1, 0, 0, 60, 60, 2.0),
        (2, 70, 10, 90, 40, 4.0),
        (3, 100, 50, 150, 110, 3.0),
    ]);
    let mut a = NoisyDetector::new(DetectorConfig::default(), 11).unwrap();
    let mut b = NoisyDetector::new(DetectorConfig::default(), 11).unwrap();
    let forward: Vec<_> = (0..50).map(|s| a.detect(&v, &h, "sofa", s)).collect();
    let backward: Vec<_> = (0..50).rev().map(|s| b.detect(&v, &h, "sofa", s)).collect();
    for (s, dets) in forward.iter().enumerate() {
        assert_eq!(dets, &backward[49 - s]);
    }
    let mut c = NoisyDetector::new(DetectorConfig::default(), 12).unwrap();
    let other: Vec<_> = (0..50).map(|s| c.detect(&v, &h, "sofa", s)).collect();
    assert_ne!(forward, other);
}

#[test]
fn far_small_objects_are_missed_more_than_near_large_ones() {
    let h = house(&[(1, "bed"), (2, "plant")]);
    // Bed: 6000 px (31% of the image) at 1.5 m; plant: 64 px at 7 m.
    let v = view(&[(1, 0, 0, 100, 60, 1.5), (2, 140, 100, 148, 108, 7.0)]);
    let mut det = NoisyDetector::new(quiet(), 3).unwrap();
    let (mut bed, mut plant) = (0, 0);
    let frames = 2000;
    for s in 0..frames {
        for d in det.detect(&v, &h, "bed", s) {
            match d.object_id {
                1 => bed += 1,
                _ => plant += 1,
            }
        }
    }
    let cfg = quiet();
    let p_bed = 1.0 - cfg.miss_probability(1.5, 6000.0 / 19200.0);
    let p_plant = 1.0 - cfg.miss_probability(7.0, 64.0 / 19200.0);
    let (r_bed, r_plant) = (bed as f64 / frames as f64, plant as f64 / frames as f64);
    assert!((r_bed - p_bed).abs() < 0.03, "bed {r_bed} vs {p_bed}");
    assert!(
        (r_plant - p_plant).abs() < 0.04,
        "plant {r_plant} vs {p_plant}"
    );
    assert!(r_bed > r_plant + 0.3);
}

#[test]
fn confusion_happens_at_the_configured_rate() {
    let h = house(&[(1, "sofa")]);
    let v = view(&[(1, 0, 0, 120, 100, 1.0)]);
    let cfg = DetectorConfig {
        confusion_rate: 0.2,
        false_positive_rate: 0.0,
        ..DetectorConfig::default()
    };
    let mut det = NoisyDetector::new(cfg, 5).unwrap();
    let (mut total, mut confused) = (0, 0);
    let (mut score_ok, mut score_conf) = (0.0, 0.0);
    for s in 0..4000 {
        for d in det.detect(&v, &h, "tv", s) {
            total += 1;
            if d.label != "sofa" {
                assert!(["armchair", "bed"].contains(&d.label.as_str()));
                assert_eq!(d.kind, DetectionKind::Confused);
                confused += 1;
                score_conf += d.score;
            } else {
                score_ok += d.score;
            }
        }
    }
    let rate = confused as f64 / total as f64;
    assert!((rate - 0.2).abs() < 0.02, "confusion rate {rate}");
    assert!(score_conf / (confused as f64) < score_ok / ((total - confused) as f64) - 0.15);
}

#[test]
fn false_goals_are_rare_and_sticky() {
    let objects: Vec<(u32, &str)> = (1..=6).map(|i| (i, "box")).chain([(7, "bed")]).collect();
    let h = house(&objects);
    let rects: Vec<_> = (1..=7)
        .map(|i| (i, (i - 1) * 22, 10, (i - 1) * 22 + 20, 60, 2.0))
        .collect();
    let v = view(&rects);
    let cfg = DetectorConfig {
        confusion_rate: 0.0,
        ..DetectorConfig::default()
    };
    let mut det = NoisyDetector::new(cfg.clone(), 9).unwrap();
    let frames = 4000;
    let mut per_object: BTreeMap<u32, usize> = BTreeMap::new();
    for s in 0..frames {
        for d in det.detect(&v, &h, "bed", s) {
            if d.label == "bed" && d.object_id != 7 {
                assert_eq!(d.kind, DetectionKind::FalseGoal);
                assert!((0.4..=0.8).contains(&d.score));
                *per_object.entry(d.object_id).or_default() += 1;
            }
        }
    }
    let total: usize = per_object.values().sum();
    let rate = total as f64 / frames as f64;
    assert!(
        (rate - cfg.false_positive_rate).abs() < 0.012,
        "false goal rate {rate}"
    );
    let top = per_object.values().max().copied().unwrap_or(0) as f64 / total as f64;
    let expected = cfg.sticky_prob + (1.0 - cfg.sticky_prob) / 6.0;
    assert!(
        (top - expected).abs() < 0.1,
        "top distractor share {top} vs {expected}"
    );
    assert_eq!(det.stats().false_goal as usize, total);
}

#[test]
fn mask_and_box_match_the_instance_pixels() {
    let h = house(&[(4, "tv")]);
    let v = view(&[(4, 10, 20, 30, 50, 1.0)]);
    let mut det = NoisyDetector::new(quiet(), 1).unwrap();
    let d = (0..20)
        .flat_map(|s| det.detect(&v, &h, "tv", s))
        .next()
        .unwrap();
    assert_eq!(d.bbox, [10.0, 20.0, 30.0, 50.0]);
    assert_eq!(d.mask_rowmajor.iter().filter(|m| **m).count(), 600);
    assert!(d.mask_rowmajor[25 * 160 + 15] && !d.mask_rowmajor[25 * 160 + 35]);
}

#[test]
fn bad_config_and_bad_view_do_not_panic() {
    let cfg = DetectorConfig {
        confusion_rate: 1.5,
        ..DetectorConfig::default()
    };
    assert!(NoisyDetector::new(cfg, 0).is_err());
    let mut det = NoisyDetector::new(DetectorConfig::default(), 0).unwrap();
    let mut v = view(&[]);
    v.instance.pop();
    assert!(det.detect(&v, &house(&[]), "tv", 0).is_empty());
    let json = serde_json::to_string(det.config()).unwrap();
    let back: DetectorConfig = serde_json::from_str(&json).unwrap();
    assert_eq!(&back, det.config());
}

#[test]
fn depth_noise_is_multiplicative_and_keeps_invalid_pixels() {
    let mut depth = vec![2.0f32; 20_000];
    depth[0] = 0.0;
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    add_depth_noise(&mut depth, 0.01, &mut rng);
    assert_eq!(depth[0], 0.0);
    let vals = &depth[1..];
    let mean = vals.iter().map(|&d| d as f64).sum::<f64>() / vals.len() as f64;
    let sd =
        (vals.iter().map(|&d| (d as f64 - mean).powi(2)).sum::<f64>() / vals.len() as f64).sqrt();
    assert!(
        (mean - 2.0).abs() < 1e-3 && (sd - 0.02).abs() < 1e-3,
        "mean {mean} sd {sd}"
    );
}

#[test]
fn builtin_lookalikes_are_data_with_reasons() {
    let pairs = builtin_lookalikes();
    assert!(pairs["chair"].contains(&"stool".to_string()));
    assert!(pairs["toilet"].contains(&"sink".to_string()));
    assert_eq!(pairs.len(), 6, "one entry per HM3D goal: {pairs:?}");
    let file: LookAlikeFile = serde_json::from_str(include_str!("../lookalikes.json")).unwrap();
    assert!(
        file.pairs
            .iter()
            .all(|p| p.why.len() > 10 && p.goal != p.looks_like)
    );
}

#[test]
fn persistent_lookalikes_pose_as_the_goal_at_true_like_scores() {
    let h = house(&[(1, "stool"), (2, "bed"), (3, "chair")]);
    let v = view(&[(1, 0, 0, 60, 60, 1.5), (2, 70, 0, 150, 60, 2.0)]);
    let cfg = DetectorConfig {
        confusion_rate: 0.0,
        false_positive_rate: 0.0,
        burst_rate: 0.0,
        ..DetectorProfile::Hard.config()
    };
    let mut det = NoisyDetector::new(cfg.clone(), 4).unwrap();
    assert_eq!(det.lookalike_objects(&h, "chair"), vec![1]);
    assert!(
        det.lookalike_objects(&h, "tv").is_empty(),
        "no tv look-alike here"
    );
    let frames = 2000;
    let (mut posing, mut own, mut scores) = (0, 0, 0.0);
    for s in 0..frames {
        for d in det.detect(&v, &h, "chair", s) {
            match (d.object_id, d.kind) {
                (1, DetectionKind::LookAlike) => {
                    assert_eq!(d.label, "chair");
                    posing += 1;
                    scores += d.score;
                }
                (1, DetectionKind::Correct) => own += 1,
                (2, kind) => assert_eq!(kind, DetectionKind::Correct),
                other => panic!("unexpected {other:?}"),
            }
        }
    }
    let seen = 1.0 - cfg.miss_probability(1.5, 3600.0 / 19200.0);
    let rate = posing as f64 / frames as f64;
    assert!((rate - 0.8 * seen).abs() < 0.04, "posing rate {rate}");
    assert!(own > 0, "it is still seen as itself in the other frames");
    assert!((scores / posing as f64 - cfg.score_mean).abs() < 0.02);
    // Without the episode draw nothing poses.
    let none = DetectorConfig {
        lookalike_episode_prob: 0.0,
        ..cfg
    };
    let mut det = NoisyDetector::new(none, 4).unwrap();
    assert!(det.lookalike_objects(&h, "chair").is_empty());
}

#[test]
fn bursts_are_short_runs_on_one_object() {
    let objects: Vec<(u32, &str)> = (1..=5).map(|i| (i, "box")).collect();
    let h = house(&objects);
    let rects: Vec<_> = (1..=5)
        .map(|i| (i, (i - 1) * 30, 10, (i - 1) * 30 + 25, 60, 2.0))
        .collect();
    let v = view(&rects);
    let cfg = DetectorConfig {
        burst_rate: 0.03,
        ..DetectorProfile::Clean.config()
    };
    let mut det = NoisyDetector::new(cfg, 21).unwrap();
    let frames = 3000u64;
    let burst: Vec<Option<u32>> = (0..frames)
        .map(|s| {
            let hits: Vec<u32> = det
                .detect(&v, &h, "bed", s)
                .into_iter()
                .filter(|d| d.label == "bed")
                .inspect(|d| assert_eq!(d.kind, DetectionKind::Burst))
                .map(|d| d.object_id)
                .collect();
            assert!(hits.len() <= 1);
            hits.first().copied()
        })
        .collect();
    let mut runs = Vec::new();
    let mut i = 0;
    while i < burst.len() {
        if let Some(id) = burst[i] {
            let mut j = i;
            while j < burst.len() && burst[j] == Some(id) {
                j += 1;
            }
            runs.push(j - i);
            i = j;
        } else {
            i += 1;
        }
    }
    assert!(runs.len() > 40, "{} bursts", runs.len());
    // Alone each burst lasts 2 or 3 frames; the rare overlapping ones cut or chain.
    let short = runs.iter().filter(|&&r| (2..=3).contains(&r)).count();
    assert!(short * 10 >= runs.len() * 8, "runs {runs:?}");
}

#[test]
fn profiles_and_overrides() {
    let clean = DetectorProfile::Clean.config();
    assert_eq!(clean.false_positive_rate, 0.0);
    assert_eq!(clean.confusion_rate, 0.0);
    assert_eq!(clean.lookalike_episode_prob, 0.0);
    assert_eq!(clean.burst_rate, 0.0);
    let hard = DetectorProfile::Hard.config();
    assert!(hard.burst_rate > 0.0 && hard.lookalike_episode_prob == 1.0);
    let c = DetectorProfile::Hard
        .config_with(Some(r#"{"false_positive_rate": 0.1}"#))
        .unwrap();
    assert_eq!(c.false_positive_rate, 0.1);
    assert_eq!(c.burst_rate, hard.burst_rate);
    let e = DetectorProfile::Default
        .config_with(Some(r#"{"fp_rate": 0.1}"#))
        .unwrap_err();
    assert!(e.to_string().contains("fp_rate"), "{e}");
    assert!(DetectorProfile::Default.config_with(Some("[1]")).is_err());
}
