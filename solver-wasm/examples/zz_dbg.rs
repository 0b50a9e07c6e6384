#[path = "../tests/common/mod.rs"]
mod common;
use proxypose_solver::detect::{DetectOptions, Detector};
use proxypose_solver::track::calibrate_first_frame;
fn main() {
    let sub = std::env::args().nth(1).unwrap();
    for case in common::load_cases_in(&sub) {
        let frames = common::decode(&case.video, case.intrinsics.width, case.intrinsics.height);
        let mut d = Detector::new(DetectOptions::default()).unwrap();
        let mut s = format!("{:14}", case.name);
        for (n, f) in frames.iter().enumerate().step_by(4) {
            let q = d.detect(&f.as_frame());
            match calibrate_first_frame(&q, &case.cube, &case.poses[n], &case.intrinsics) {
                Some(c) => s += &format!(" {:+.2}", c.2),
                None => s += "   -- ",
            }
        }
        println!("{s}");
    }
}
