//! Developer diagnostic: signed outward offsets of detected edges against the
//! truth, by face size, on renders of a cube at depth Z (default 2.2):
//! `BLUR=2.0 cargo run --release -p proxypose-solver --example small_face_bias -- 2.2 deg`.
use nalgebra::{Vector2, Vector3};
use proxypose_solver::canonical::canonical_pose;
use proxypose_solver::pose::so3_exp;
use proxypose_solver::synth::*;
use proxypose_solver::*;
fn main() {
    let z: f64 = std::env::args()
        .nth(1)
        .map(|v| v.parse().unwrap())
        .unwrap_or(2.2);
    let deg = std::env::args().nth(2).is_some();
    let k = Intrinsics::from_fov_deg(512, 512, 45.0).unwrap();
    let cube = Cube::for_image(512, k.fy);
    let mut rng = Rng::new(5);
    let mut buckets: Vec<Vec<f64>> = vec![Vec::new(); 4];
    let mut corner_err = Vec::new();
    for i in 0..80 {
        let q = Vector2::new(200.0 + 112.0 * rng.uniform(), 200.0 + 112.0 * rng.uniform());
        let p0 = canonical_pose(&k, q);
        let w = Vector3::new(rng.normal(), rng.normal(), rng.normal()) * 0.6;
        let p = Pose::new(so3_exp(&w) * p0.r, p0.t * z);
        let mut img = render(&cube, &p, &k, AntiAlias::Supersample(2));
        if deg {
            img = chroma_420_round_trip(&add_gaussian_noise(
                &gaussian_blur(
                    &img,
                    std::env::var("BLUR")
                        .map(|v| v.parse().unwrap())
                        .unwrap_or(1.0),
                ),
                3.0,
                i,
            ));
        }
        let mut det = Detector::new(DetectOptions {
            min_area: 200.0,
            ..Default::default()
        })
        .unwrap();
        let proj = proxypose_solver::matching::project_faces(&cube, &p, &k);
        for qd in det.detect(&img.as_frame()) {
            let Some(pf) = proj[qd.color.index()] else {
                continue;
            };
            let c = qd.corners.iter().fold(Vector2::zeros(), |a, b| a + b) / 4.0;
            for j in 0..4 {
                let (a, b) = (qd.corners[j], qd.corners[(j + 1) % 4]);
                let d = (b - a).normalize();
                let mut n = Vector2::new(d.y, -d.x);
                if n.dot(&(a - c)) < 0.0 {
                    n = -n;
                }
                let m = (a + b) / 2.0;
                // nearest true edge midpoint
                let gm = (0..4)
                    .map(|e| (pf[e] + pf[(e + 1) % 4]) / 2.0)
                    .min_by(|x, y| (x - m).norm().total_cmp(&(y - m).norm()))
                    .unwrap();
                let s = n.dot(&(m - gm));
                let bk = if qd.area < 600.0 {
                    0
                } else if qd.area < 1200.0 {
                    1
                } else if qd.area < 2500.0 {
                    2
                } else {
                    3
                };
                buckets[bk].push(s);
            }
            for cc in qd.corners {
                corner_err.push(pf.iter().map(|x| (x - cc).norm()).fold(1e9, f64::min));
            }
        }
    }
    for (i, b) in buckets.iter().enumerate() {
        if b.is_empty() {
            continue;
        }
        let m = b.iter().sum::<f64>() / b.len() as f64;
        let sd = (b.iter().map(|x| (x - m).powi(2)).sum::<f64>() / b.len() as f64).sqrt();
        println!(
            "area bucket {i}: n {} mean outward {m:+.3} sd {sd:.3}",
            b.len()
        );
    }
    corner_err.sort_by(|a, b| a.total_cmp(b));
    println!(
        "corners: median {:.3} p90 {:.3}",
        corner_err[corner_err.len() / 2],
        corner_err[corner_err.len() * 9 / 10]
    );
}
