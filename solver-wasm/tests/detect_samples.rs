//! Detection on the sample cases: detected corners against the true projected
//! vertices.

mod common;

use nalgebra::Vector2;
use proxypose_solver::{Cube, DetectOptions, Detector, Face, Intrinsics, Pose, Quad};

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
        .map(|c| {
            proj.iter()
                .map(|p| (p - c).norm())
                .fold(f64::INFINITY, f64::min)
        })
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
                    println!(
                        "{} f{i} {:?} cos {cos:.2} area {:.0} refined {} rms {:.2} err {:?}",
                        case.name,
                        q.color,
                        q.area,
                        q.refined,
                        q.edge_rms,
                        e.iter()
                            .map(|x| (x * 100.0).round() / 100.0)
                            .collect::<Vec<_>>()
                    );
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

/// Issue check: per-frame PnP from detected faces, with the true pose of the
/// previous frame as the prior, has a median rotation error under 1 degree.
/// The detector and camera are calibrated on frame 1 (whose pose is the known
/// canonical pose) exactly as the tracker does.
#[test]
fn per_frame_pnp_on_sample_videos() {
    use proxypose_solver::matching::identity_colors;
    use proxypose_solver::pose::rotation_angle;
    use proxypose_solver::track::calibrate_first_frame;
    use proxypose_solver::{canonical_pose, FrameSolver, FrameStatus, SolveOptions};
    let cases = common::load_cases();
    let mut all = Vec::new();
    for case in &cases {
        let frames = common::decode(&case.video, case.intrinsics.width, case.intrinsics.height);
        let first = canonical_pose(
            &case.intrinsics,
            nalgebra::Vector2::new(case.query[0], case.query[1]),
        );
        let quads = Detector::new(DetectOptions::default())
            .unwrap()
            .detect(&frames[0].as_frame());
        let (dx, dy, shift) = calibrate_first_frame(&quads, &case.cube, &first, &case.intrinsics)
            .expect("frame 1 of every sample case calibrates");
        let mut k = case.intrinsics;
        k.cx += dx;
        k.cy += dy;
        let mut opts = SolveOptions::default();
        opts.detect.silhouette_shift_px = shift;
        let mut solver = FrameSolver::new(k, case.cube, opts).unwrap();
        let mut rot = Vec::new();
        let mut trans = Vec::new();
        for (i, fr) in frames.iter().enumerate().skip(1) {
            let prior = case.poses[i - 1];
            let r = solver
                .solve(&fr.as_frame(), Some(&prior), &identity_colors())
                .unwrap();
            if r.status != FrameStatus::Detected {
                continue;
            }
            let p = r.pose.unwrap();
            rot.push(rotation_angle(&p.r, &case.poses[i].r).to_degrees());
            trans.push((p.t - case.poses[i].t).norm() * 1000.0);
        }
        all.extend(rot.iter().copied());
        rot.sort_by(|a, b| a.total_cmp(b));
        trans.sort_by(|a, b| a.total_cmp(b));
        let n = rot.len();
        println!(
            "{}: {n}/{} frames detected; rotation error median {:.3} deg, p90 {:.3}; translation median {:.2} mm",
            case.name,
            frames.len() - 1,
            rot[n / 2],
            rot[n * 9 / 10],
            trans[n / 2]
        );
        assert!(
            n + 4 >= frames.len() - 1,
            "{}: only {n} frames detected",
            case.name
        );
    }
    if all.is_empty() {
        return;
    }
    all.sort_by(|a, b| a.total_cmp(b));
    let median = all[all.len() / 2];
    println!(
        "all cases: median rotation error {median:.3} deg over {} frames",
        all.len()
    );
    assert!(median < 1.0, "median rotation error {median:.3} deg");
}
