//! Detection on the sample cases: detected corners against the true projected
//! vertices.

mod common;

use nalgebra::Vector2;
use proxypose_solver::{Cube, Detector, DetectOptions, Face, Intrinsics, Pose, Quad};

/// For each detected quad whose colour is a visible face, the distance of each
/// corner to the nearest projected vertex of that face.
fn corner_errors(q: &Quad, cube: &Cube, pose: &Pose, k: &Intrinsics) -> Vec<f64> {
    let proj: Vec<Vector2<f64>> = cube
        .face_corners(q.color)
        .iter()
        .map(|v| k.project(&pose.apply(v)))
        .collect();
    q.corners
        .iter()
        .map(|c| proj.iter().map(|p| (p - c).norm()).fold(f64::INFINITY, f64::min))
        .collect()
}

fn visible(cube: &Cube, pose: &Pose, f: Face) -> f64 {
    let c = pose.apply(&cube.face_center(f));
    -(pose.r * f.normal()).dot(&c.normalize())
}

#[test]
fn corners_on_sample_videos() {
    let cases = common::load_cases();
    for case in &cases {
        let frames = common::decode(&case.video, case.intrinsics.width, case.intrinsics.height);
        assert_eq!(frames.len(), case.poses.len(), "{}", case.name);
        let mut det = Detector::new(DetectOptions::default()).unwrap();
        let mut errs = Vec::new();
        let mut faces = 0;
        for (i, fr) in frames.iter().enumerate() {
            let quads = det.detect(&fr.as_frame());
            faces += quads.len();
            for q in &quads {
                let cos = visible(&case.cube, &case.poses[i], q.color);
                let e = corner_errors(q, &case.cube, &case.poses[i], &case.intrinsics);
                if std::env::var("PP_DEBUG").is_ok() {
                    println!("{} f{i} {:?} cos {cos:.2} area {:.0} refined {} rms {:.2} err {:?}", case.name, q.color, q.area, q.refined, q.edge_rms, e.iter().map(|x| (x * 100.0).round() / 100.0).collect::<Vec<_>>());
                }
                errs.extend(e);
            }
        }
        errs.sort_by(|a, b| a.total_cmp(b));
        let n = errs.len();
        println!(
            "{}: {} faces in {} frames; corner error median {:.3} px, p90 {:.3}, max {:.3}",
            case.name,
            faces,
            frames.len(),
            errs[n / 2],
            errs[n * 9 / 10],
            errs[n - 1]
        );
    }
}
