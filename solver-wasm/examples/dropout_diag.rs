//! Developer diagnostic: per-frame translation error split into depth (along
//! the line of sight) and lateral parts, smoothed and per-frame, and the
//! outward bias of each face's corners against ground truth (`face:area:px`);
//! `or d` is the depth error of the translation fitted to the frame's corners
//! with the true rotation (what the corners alone say about depth):
//! `cargo run --release -p proxypose-solver --example dropout_diag -- [CASE] [--no-smooth]`
#[path = "../tests/common/mod.rs"]
mod common;

use nalgebra::Vector2;
use proxypose_solver::metrics::{align, MM_PER_UNIT};
use proxypose_solver::track::TrackerOptions;

fn main() {
    let name = std::env::args().nth(1).unwrap_or_else(|| "dropout".into());
    let mut opts = TrackerOptions::default();
    if std::env::args().any(|a| a == "--no-smooth") {
        opts.smooth = None;
    }
    for case in common::load_cases()
        .iter()
        .filter(|c| c.name.starts_with(&name))
    {
        let frames = common::decode(&case.video, case.intrinsics.width, case.intrinsics.height);
        let r = common::pushed(case, &frames, opts).finish().unwrap();
        println!(
            "{} reg {:?} sil {:.3}",
            case.name, r.registration_px, r.silhouette_shift_px
        );
        let k = r.video_intrinsics();
        let sm = align(&r.poses(), &case.poses).unwrap().poses;
        let pf_poses: Vec<_> = r.frames.iter().map(|f| f.frame_pose).collect();
        let pf = align(&pf_poses, &case.poses).unwrap().poses;
        let (mut sd, mut sl, mut pd, mut pl) = (0.0, 0.0, 0.0, 0.0);
        for (i, f) in r.frames.iter().enumerate() {
            let g = &case.poses[i];
            let u = g.t.normalize();
            let split = |p: &proxypose_solver::Pose| {
                let e = (p.t - g.t) * MM_PER_UNIT;
                let d = e.dot(&u);
                (d, (e - u * d).norm())
            };
            let (d1, l1) = split(&sm[i]);
            let (d2, l2) = split(&pf[i]);
            sd += d1.abs();
            sl += l1;
            pd += d2.abs();
            pl += l2;
            let mut faces = String::new();
            for o in &f.faces {
                let vs = o.face.vertices();
                let gtc: Vec<Vector2<f64>> = vs
                    .iter()
                    .map(|&v| k.project(&g.apply(&case.cube.vertex(v))))
                    .collect();
                let c = gtc.iter().fold(Vector2::zeros(), |a, b| a + b) / 4.0;
                let out: f64 = (0..4)
                    .map(|j| (o.corners[j] - gtc[j]).dot(&(gtc[j] - c).normalize()))
                    .sum::<f64>()
                    / 4.0;
                faces += &format!(" {:?}:{:.0}:{:+.2}", o.face, o.area, out);
            }
            // Translation from this frame's corners with the true rotation.
            let mut tr = f.frame_pose.t;
            let corr = proxypose_solver::frame::correspondences(&f.faces, &case.cube);
            if !corr.is_empty() {
                for _ in 0..10 {
                    let mut h = nalgebra::Matrix3::<f64>::zeros();
                    let mut b = nalgebra::Vector3::<f64>::zeros();
                    for c in &corr {
                        let x = g.r * c.object + tr;
                        let (fx, fy) = (k.fx, k.fy);
                        let u = Vector2::new(fx * x.x / x.z + k.cx, fy * x.y / x.z + k.cy);
                        let r = u - c.image;
                        let j = nalgebra::Matrix2x3::new(
                            fx / x.z,
                            0.0,
                            -fx * x.x / (x.z * x.z),
                            0.0,
                            fy / x.z,
                            -fy * x.y / (x.z * x.z),
                        );
                        h += j.transpose() * j;
                        b += j.transpose() * r;
                    }
                    tr -= h.try_inverse().unwrap() * b;
                }
            }
            let e_or = (tr - g.t) * MM_PER_UNIT;
            let d_or = e_or.dot(&u);
            println!(
                "f{:02} or d {:+6.1} rot sm {:.2}",
                i,
                d_or,
                proxypose_solver::pose::rotation_angle(&sm[i].r, &g.r).to_degrees()
            );
            println!(
                "f{:02} {:9} sm d {:+6.1} l {:5.1} | pf d {:+6.1} l {:5.1} | z {:.3}{}",
                i,
                format!("{:?}", f.status),
                d1,
                l1,
                d2,
                l2,
                g.t.z,
                faces
            );
        }
        let n = r.frames.len() as f64;
        println!(
            "mean |depth| sm {:.2} lat {:.2}  pf {:.2} lat {:.2}",
            sd / n,
            sl / n,
            pd / n,
            pl / n
        );
    }
}
