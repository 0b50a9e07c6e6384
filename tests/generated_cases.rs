//! The generated proxy cases (`cases.rs`, `make_cases`): every spec keeps the
//! cube in the frame and shows what its name says, a case is written in the
//! sample cases' layout, and the same spec gives the same bytes.

use proxypose::gt::GroundTruth;
use proxypose_e2e::cases::{
    all_cases, check_framing, face_counts, is_current, sample_cases, trajectory, write_case,
    CaseSpec, Ending,
};
use proxypose_solver::pose::rotation_angle;
use proxypose_solver::{canonical_pose, Pose};

#[test]
fn specs_are_framed_and_varied() {
    let all = all_cases();
    assert!(all.len() >= 30, "{} cases", all.len());
    let mut names: Vec<_> = all.iter().map(|c| c.name).collect();
    names.sort_unstable();
    names.dedup();
    assert_eq!(names.len(), all.len(), "case names repeat");
    assert_eq!(sample_cases().len(), 6);
    assert!(sample_cases().iter().any(|c| c.name.starts_with("clean")));
    for c in &all {
        let poses = trajectory(c);
        assert_eq!(poses.len(), c.frames, "{}", c.name);
        check_framing(c, &poses).unwrap();
        let k = c.camera();
        let p0 = canonical_pose(&k, nalgebra::Vector2::new(c.query[0], c.query[1]));
        assert!(rotation_angle(&poses[0].r, &p0.r) < 1e-12 && (poses[0].t - p0.t).norm() < 1e-12);
        let steps: Vec<f64> = poses
            .windows(2)
            .map(|w| rotation_angle(&w[0].r, &w[1].r).to_degrees())
            .collect();
        let max = steps.iter().copied().fold(0.0, f64::max);
        assert!(max < 20.0, "{}: {max:.1} deg in one frame", c.name);
        let faces = face_counts(c, &poses, 1.0);
        assert_eq!(faces[0], 3, "{}: frame 1 shows {} faces", c.name, faces[0]);
        let want = match c.ending {
            Ending::Free => continue,
            Ending::OneFace { frames } => (1, frames),
            Ending::TwoFaces { frames } => (2, frames),
        };
        let tail = &faces[c.frames - want.1..];
        assert!(
            tail.iter().all(|&f| f == want.0),
            "{}: faces at the end {tail:?}",
            c.name
        );
    }
}

#[test]
fn a_case_is_written_in_the_sample_layout_and_reproducibly() {
    let spec = CaseSpec {
        width: 128,
        height: 96,
        frames: 8,
        query: [70.0, 40.0],
        blur: 0.8,
        noise: 3.0,
        drift: 0.1,
        chroma: true,
        fade: vec![5],
        ..CaseSpec::base("tiny", "a small test case", 7, [0.0, 0.0])
    };
    let dir = tempfile::tempdir().unwrap();
    let (a, b) = (dir.path().join("a"), dir.path().join("b"));
    assert!(!is_current(&spec, &a));
    write_case(&spec, &a).unwrap();
    write_case(&spec, &b).unwrap();
    assert!(is_current(&spec, &a));
    let bytes = |d: &std::path::Path, f: &str| std::fs::read(d.join(f)).unwrap();
    assert_eq!(
        bytes(&a, "video.mp4"),
        bytes(&b, "video.mp4"),
        "the encoder is not deterministic"
    );
    assert_eq!(bytes(&a, "gt.json"), bytes(&b, "gt.json"));

    let gt = GroundTruth::load(a.join("gt.json")).unwrap();
    assert_eq!(gt.frames.len(), 8);
    assert_eq!((gt.intrinsics.width, gt.intrinsics.height), (128, 96));
    assert_eq!(gt.query, Some([70.0, 40.0]));
    assert_eq!(gt.dropped_frames, vec![5]);
    let poses: Vec<Pose> = gt.poses();
    for (p, q) in poses.iter().zip(trajectory(&spec)) {
        assert!(rotation_angle(&p.r, &q.r) < 1e-12 && (p.t - q.t).norm() < 1e-12);
    }
    let v: serde_json::Value = serde_json::from_slice(&bytes(&a, "gt.json")).unwrap();
    assert_eq!(v["spec"]["name"], "tiny");
    // A changed spec is not current.
    let other = CaseSpec { noise: 4.0, ..spec };
    assert!(!is_current(&other, &a));
}
