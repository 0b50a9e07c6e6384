//! The whole tracking pipeline (detect, match, predict, smooth) on synthetic
//! proxy videos made by the project's renderer, and on the sample cases when
//! `../shared` is present.

mod common;

use proxypose_solver::metrics::{evaluate, EvalOptions};
use proxypose_solver::pose::rotation_angle;
use proxypose_solver::track::{InitSource, Tracker, TrackerOptions};
use proxypose_solver::{canonical_pose, FrameStatus, TrackFile};

fn track(
    s: &common::Synthetic,
    query: Option<[f64; 2]>,
    opts: TrackerOptions,
) -> proxypose_solver::TrackResult {
    let mut t = Tracker::new(s.intrinsics, s.cube, query, opts).unwrap();
    for f in &s.frames {
        t.push(&f.as_frame()).unwrap();
    }
    t.finish().unwrap()
}

#[test]
fn synthetic_degraded_video_tracks_accurately() {
    let s = common::synthetic(49, [300.0, 220.0], 3.0, true, 5);
    let r = track(&s, Some(s.query), TrackerOptions::default());
    assert_eq!(r.init, InitSource::Query);
    assert!(r.frames.iter().all(|f| f.status == FrameStatus::Detected));
    let m = evaluate(&r.poses(), &s.poses, &s.intrinsics, &EvalOptions::default()).unwrap();
    println!(
        "synthetic: ATE {:.2} mm, ARE {:.3} deg, RPE-t {:.2} mm, RPE-r {:.3} deg, 2D {:.3} px",
        m.ate_mm, m.are_deg, m.rpe_t_mm, m.rpe_r_deg, m.dist_2d_px
    );
    assert!(
        m.are_deg < 0.5 && m.ate_mm < 3.0 && m.dist_2d_px < 0.5,
        "{m:?}"
    );
    // Our own renderer follows the pixel convention of docs/conventions.md,
    // Camera: nothing to correct.
    assert!(r.registration_px[0].abs() < 0.15 && r.registration_px[1].abs() < 0.15);
    assert!(r.silhouette_shift_px.abs() < 0.15);
}

#[test]
fn query_is_found_in_frame_one_when_not_given() {
    let s = common::synthetic(12, [270.0, 300.0], 2.0, true, 9);
    let r = track(&s, None, TrackerOptions::default());
    assert_eq!(r.init, InitSource::Detected);
    let q = r.query.unwrap();
    assert!(
        (q[0] - 270.0).abs() < 0.5 && (q[1] - 300.0).abs() < 0.5,
        "{q:?}"
    );
    let expect = canonical_pose(&s.intrinsics, nalgebra::Vector2::new(270.0, 300.0));
    assert!(rotation_angle(&r.frames[0].pose.r, &expect.r).to_degrees() < 0.3);
}

#[test]
fn lost_frames_are_predicted_and_tracking_resumes() {
    let mut s = common::synthetic(30, [256.0, 256.0], 3.0, false, 1);
    for i in [10, 11, 20] {
        s.frames[i].data.fill(0);
    }
    let r = track(&s, Some(s.query), TrackerOptions::default());
    for i in [10, 11, 20] {
        assert_eq!(r.frames[i].status, FrameStatus::Predicted);
    }
    // A gap of two frames is bridged by the smoother but flagged; a single
    // missing frame between good ones is interpolated and trusted.
    assert!(r.frames[10].suspect && r.frames[11].suspect);
    assert_eq!(r.frames[12].status, FrameStatus::Detected);
    let m = evaluate(&r.poses(), &s.poses, &s.intrinsics, &EvalOptions::default()).unwrap();
    assert!(m.max_rot_err_deg < 2.0, "{m:?}");
}

#[test]
fn fast_spin_does_not_flip_faces() {
    // 12 degrees a frame: the constant-velocity prior must carry each face to
    // the right quad, and a wrong assignment must be caught and re-matched.
    let s = common::synthetic(40, [256.0, 256.0], 12.0, true, 3);
    let r = track(&s, Some(s.query), TrackerOptions::default());
    let m = evaluate(&r.poses(), &s.poses, &s.intrinsics, &EvalOptions::default()).unwrap();
    println!(
        "fast spin: ARE {:.3} deg, max {:.3} deg",
        m.are_deg, m.max_rot_err_deg
    );
    assert!(m.max_rot_err_deg < 5.0, "{m:?}");
}

#[test]
fn track_document_round_trips() {
    let s = common::synthetic(8, [300.0, 220.0], 3.0, false, 2);
    let mut r = track(&s, Some(s.query), TrackerOptions::default());
    // A face the image border cut keeps which corners were not observed.
    r.frames[3].faces[0].clipped = [true, false, false, true];
    let doc = TrackFile::from_result(&r);
    let text = serde_json::to_string(&doc).unwrap();
    assert_eq!(text.matches("\"clipped\"").count(), 1);
    let back: TrackFile = serde_json::from_str(&text).unwrap();
    back.validate().unwrap();
    assert_eq!(back.frames.len(), 8);
    let again = back.to_result();
    for (a, b) in again.frames.iter().zip(&r.frames) {
        assert!((a.pose.t - b.pose.t).norm() < 1e-12);
        assert_eq!(a.faces, b.faces);
    }
    assert_eq!(
        again.correspondences()[3].len(),
        r.correspondences()[3].len()
    );
    assert_eq!(
        r.correspondences()[3].len() + 2,
        4 * r.frames[3].faces.len()
    );
    // Readers accept extra fields.
    let mut v: serde_json::Value = serde_json::from_str(&text).unwrap();
    v["settings"] = serde_json::json!({"anything": 1});
    let _: TrackFile = serde_json::from_value(v).unwrap();
}

#[test]
fn sudden_turn_is_recovered() {
    // A 50-degree turn between two frames (a generation glitch): the prediction
    // is far off, the assignment must come from colour and re-matching.
    use nalgebra::Vector3;
    use proxypose_solver::pose::so3_exp;
    use proxypose_solver::{render, AntiAlias, Pose};
    let mut s = common::synthetic(30, [256.0, 256.0], 2.0, false, 4);
    let turn = so3_exp(&(Vector3::new(0.2, 0.3, 1.0).normalize() * 50f64.to_radians()));
    for i in 15..30 {
        let p = s.poses[i];
        s.poses[i] = Pose::new(turn * p.r, p.t);
        s.frames[i] = render(
            &s.cube,
            &s.poses[i],
            &s.intrinsics,
            AntiAlias::Supersample(2),
        );
    }
    let opts = TrackerOptions {
        smooth: None,
        ..Default::default()
    };
    let r = track(&s, Some(s.query), opts);
    for i in 15..30 {
        let e = rotation_angle(&r.frames[i].pose.r, &s.poses[i].r).to_degrees();
        assert!(e < 2.0, "frame {i}: {e:.2} deg");
    }
}
