//! End to end across the crates: the solver renders a proxy video, the native
//! crate encodes it as H.264 and decodes it frame by frame, the solver tracks
//! and scores it; the track document survives a write and a read.

use proxypose::video::open_video;
use proxypose_e2e::{trajectory, write_proxy_video};
use proxypose_solver::metrics::{evaluate, EvalOptions};
use proxypose_solver::track::{Tracker, TrackerOptions};
use proxypose_solver::{Cube, Intrinsics, TrackFile};

#[test]
fn rendered_encoded_decoded_tracked() {
    let dir = tempfile::tempdir().unwrap();
    let video = dir.path().join("proxy.mp4");
    let k = Intrinsics::from_fov_deg(512, 512, 45.0).unwrap();
    let cube = Cube::for_image(512, k.fy);
    let query = [290.0, 240.0];
    let gt = trajectory(&k, query, 49);
    write_proxy_video(&video, &k, &cube, &gt);

    let mut src = open_video(&video).unwrap();
    let mut tracker = Tracker::new(k, cube, Some(query), TrackerOptions::default()).unwrap();
    let mut n = 0;
    while let Some(frame) = src.next_frame().unwrap() {
        tracker.push(&frame.as_frame()).unwrap();
        n += 1;
    }
    assert_eq!(n, 49);
    let r = tracker.finish().unwrap();
    let m = evaluate(&r.poses(), &gt, &k, &EvalOptions::default()).unwrap();
    println!(
        "H.264 round trip: ATE {:.2} mm, ARE {:.3} deg, RPE-t {:.2} mm, RPE-r {:.3} deg, 2D {:.3} px",
        m.ate_mm, m.are_deg, m.rpe_t_mm, m.rpe_r_deg, m.dist_2d_px
    );
    assert!(
        m.are_deg < 0.5 && m.ate_mm < 3.0 && m.dist_2d_px < 0.5,
        "{m:?}"
    );
    assert!(m.max_rot_err_deg < 2.0);

    let doc = TrackFile::from_result(&r);
    let text = serde_json::to_string_pretty(&doc).unwrap();
    let back: TrackFile = serde_json::from_str(&text).unwrap();
    back.validate().unwrap();
    let again = evaluate(&back.poses(), &gt, &k, &EvalOptions::default()).unwrap();
    assert!((again.ate - m.ate).abs() < 1e-12);
}
