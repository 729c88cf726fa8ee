//! Unit tests of object registration and merging (`super`).

use super::*;

fn cfg() -> ObjectConfig {
    ObjectConfig::default()
}

/// Points on the faces of a box, 1 cm apart.
pub(crate) fn box_points(min: [f32; 3], max: [f32; 3]) -> Vec<Point3<f32>> {
    let mut out = Vec::new();
    let step = 0.01;
    let n = |a: usize| (((max[a] - min[a]) / step).round() as usize).max(1);
    for i in 0..=n(0) {
        for j in 0..=n(1) {
            for k in 0..=n(2) {
                let on_face = i == 0 || i == n(0) || j == 0 || j == n(1) || k == 0 || k == n(2);
                if on_face {
                    out.push(Point3::new(
                        min[0] + i as f32 * step,
                        min[1] + j as f32 * step,
                        min[2] + k as f32 * step,
                    ));
                }
            }
        }
    }
    out
}

fn obs(label: &str, min: [f32; 3], max: [f32; 3]) -> Observation {
    Observation::from_points(label.into(), 0.8, &box_points(min, max), &cfg()).unwrap()
}

#[test]
fn same_box_twice_is_one_confirmed_object() {
    let vocab = Vocabulary::builtin().unwrap();
    let mut s = ObjectStore::new(&cfg());
    let o = s.integrate(
        vec![obs("chair", [1.0, 0.0, 0.0], [1.5, 0.5, 0.9])],
        1,
        1,
        &cfg(),
        &vocab,
    );
    assert_eq!((o.created, o.newly_confirmed.len()), (1, 0));
    let o = s.integrate(
        vec![obs("chair", [1.01, 0.0, 0.0], [1.5, 0.5, 0.9])],
        2,
        2,
        &cfg(),
        &vocab,
    );
    assert_eq!((o.created, o.matched), (0, 1));
    assert_eq!(o.newly_confirmed, vec![1]);
    let t = s.get(1).unwrap();
    assert_eq!((t.observations, t.frames.clone()), (2, vec![1, 2]));
    assert!(t.voxels.len() <= cfg().max_voxels_per_object);
    assert!((t.confidence() - 0.8).abs() < 1e-6);
}

#[test]
fn two_detections_in_one_frame_count_one_observation() {
    let vocab = Vocabulary::builtin().unwrap();
    let mut s = ObjectStore::new(&cfg());
    let a = obs("table", [0.0, 0.0, 0.0], [1.0, 1.0, 0.75]);
    let o = s.integrate(vec![a.clone(), a], 5, 1, &cfg(), &vocab);
    assert_eq!((o.created, o.matched), (1, 1));
    assert_eq!(s.get(1).unwrap().observations, 1);
    assert!(o.newly_confirmed.is_empty());
}

#[test]
fn majority_label_wins_and_stale_unconfirmed_are_pruned() {
    let vocab = Vocabulary::builtin().unwrap();
    let mut s = ObjectStore::new(&cfg());
    for (i, l) in ["shelf", "cabinet", "cabinet"].iter().enumerate() {
        s.integrate(
            vec![obs(l, [0.0, 0.0, 0.0], [0.8, 0.4, 1.2])],
            i as u64,
            i as u64,
            &cfg(),
            &vocab,
        );
    }
    assert_eq!(s.len(), 1);
    assert_eq!(s.get(1).unwrap().label, "cabinet");
    s.integrate(
        vec![obs("cup", [3.0, 0.0, 0.8], [3.1, 0.1, 0.92])],
        9,
        10,
        &cfg(),
        &vocab,
    );
    assert_eq!(s.prune_unconfirmed(10 + 201, 200), vec![2]);
    assert_eq!(s.len(), 1);
}

#[test]
fn sparse_views_match_by_centroid() {
    let vocab = Vocabulary::builtin().unwrap();
    let mut s = ObjectStore::new(&cfg());
    let far = |x: f32| {
        let pts: Vec<_> = (0..12)
            .map(|i| Point3::new(x + (i % 4) as f32 * 0.05, 0.0, 0.5 + (i / 4) as f32 * 0.05))
            .collect();
        Observation::from_points("lamp".into(), 0.5, &pts, &cfg()).unwrap()
    };
    s.integrate(vec![far(2.0)], 1, 1, &cfg(), &vocab);
    let o = s.integrate(vec![far(2.12)], 2, 2, &cfg(), &vocab);
    assert_eq!(o.matched, 1);
    let o = s.integrate(vec![far(2.7)], 3, 3, &cfg(), &vocab);
    assert_eq!(o.created, 1);
}
