//! Frame 1's colour erosion (px, what `TrackerOptions::max_color_erosion_px`
//! compares): how far inside each face's refined outline the colour threshold
//! stops labelling, (area − labelled pixels) / perimeter, the median over
//! faces of at least 800 px², on the sample videos (threshold 70) and on six
//! synthetic sequences of every kind (thresholds 70 / 100 / 130):
//! `cargo run --release -p proxypose-solver --example erosion_band`
#[path = "../tests/common/mod.rs"]
mod common;
#[path = "../tests/synth_seq/mod.rs"]
mod synth_seq;

use proxypose_solver::track::color_erosion_px;
use proxypose_solver::{Detector, FrameRef};

fn band(frame: &FrameRef<'_>, thr: f64) -> f64 {
    let o = proxypose_solver::DetectOptions {
        color_threshold: thr,
        ..Default::default()
    };
    let quads = Detector::new(o).unwrap().detect(frame);
    color_erosion_px(&quads, 800.0).unwrap_or(f64::NAN)
}

fn main() {
    for sub in ["cases", "cases-hard"] {
        for case in common::load_cases_in(sub) {
            let frames = common::decode(&case.video, case.intrinsics.width, case.intrinsics.height);
            println!("{:14} {:.2}", case.name, band(&frames[0].as_frame(), 70.0));
        }
    }
    for kind in synth_seq::Kind::HARD
        .iter()
        .chain(synth_seq::Kind::ALL.iter())
    {
        let bands: Vec<String> = (0..6)
            .map(|i| {
                let s = synth_seq::generate(*kind, 1000 + i);
                let f = s.frames[0].as_frame();
                format!(
                    "{:.2}/{:.2}/{:.2}",
                    band(&f, 70.0),
                    band(&f, 100.0),
                    band(&f, 130.0)
                )
            })
            .collect();
        println!("{:12} {}", kind.name(), bands.join(" "));
    }
}
