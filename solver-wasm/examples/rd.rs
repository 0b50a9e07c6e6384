// Developer diagnostic: worst corners of render-then-detect.
use nalgebra::{Vector2, Vector3};
use proxypose_solver::canonical::canonical_pose;
use proxypose_solver::pose::so3_exp;
use proxypose_solver::synth::*;
use proxypose_solver::*;
fn main() {
    let deg = std::env::args().nth(1).is_some();
    let k = Intrinsics::from_fov_deg(512, 512, 45.0).unwrap();
    let cube = Cube::for_image(512, k.fy);
    let mut rng = Rng::new(11);
    for i in 0..60 {
        let q = Vector2::new(150.0 + 212.0 * rng.uniform(), 150.0 + 212.0 * rng.uniform());
        let p0 = canonical_pose(&k, q);
        let w = Vector3::new(rng.normal(), rng.normal(), rng.normal()) * 0.5;
        let dt = Vector3::new(rng.normal() * 0.05, rng.normal() * 0.05, rng.normal() * 0.15);
        let p = Pose::new(so3_exp(&w) * p0.r, p0.t + dt);
        let mut img = render(&cube, &p, &k, if deg { AntiAlias::Supersample(2) } else { AntiAlias::Exact });
        if deg { img = chroma_420_round_trip(&add_gaussian_noise(&gaussian_blur(&img, 1.5), 4.0, i)); }
        let mut det = Detector::new(DetectOptions::default()).unwrap();
        for qd in det.detect(&img.as_frame()) {
            if qd.area < 800.0 { continue; }
            let proj: Vec<_> = cube.face_corners(qd.color).iter().map(|v| k.project(&p.apply(v))).collect();
            let e: Vec<f64> = qd.corners.iter().map(|c| proj.iter().map(|p| (p - c).norm()).fold(f64::INFINITY, f64::min)).collect();
            let m = e.iter().cloned().fold(0.0, f64::max);
            if m > 0.4 {
                let vis: Vec<_> = visible_faces(&cube, &p, &k).iter().map(|(f, c)| (f.label(), (proxypose_solver::detect::polygon::signed_area(c).abs()) as i32)).collect();
                println!("img {i} {:?} area {:.0} refined {} rms {:.2} err {:?} vis {:?}", qd.color, qd.area, qd.refined, qd.edge_rms, e.iter().map(|x| (x*100.0).round()/100.0).collect::<Vec<_>>(), vis);
            }
        }
    }
}
