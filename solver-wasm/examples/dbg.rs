//! Developer diagnostic: per-frame PnP on the sample cases with options from
//! the command line: `cargo run --release --example dbg -- window=6 offset=0.75`.
#[path = "../tests/common/mod.rs"]
mod common;
use proxypose_solver::matching::identity_colors;
use proxypose_solver::pose::rotation_angle;
use proxypose_solver::*;

fn main() {
    let mut opts = SolveOptions::default();
    let mut offset = 0.0;
    for a in std::env::args().skip(1) {
        let (k, v) = a.split_once('=').unwrap();
        let v: f64 = v.parse().unwrap();
        match k {
            "window" => opts.detect.edge_window = v as usize,
            "thr" => opts.detect.color_threshold = v,
            "huber" => opts.huber_px = v,
            "offset" => offset = v,
            "refine" => {
                opts.detect.refinement = if v > 0.0 {
                    detect::CornerRefinement::EdgeLines
                } else {
                    detect::CornerRefinement::None
                }
            }
            _ => panic!("unknown {k}"),
        }
    }
    let mut all = Vec::new();
    for case in common::load_cases() {
        let frames = common::decode(&case.video, 512, 512);
        let mut k = case.intrinsics;
        k.cx -= offset;
        k.cy -= offset;
        let mut solver = FrameSolver::new(k, case.cube, opts).unwrap();
        let mut rot = Vec::new();
        let mut tr = Vec::new();
        for (i, fr) in frames.iter().enumerate() {
            let prior = case.poses[i.saturating_sub(1)];
            let r = solver
                .solve(&fr.as_frame(), Some(&prior), &identity_colors())
                .unwrap();
            if r.status != FrameStatus::Detected {
                continue;
            }
            let p = r.pose.unwrap();
            let e = rotation_angle(&p.r, &case.poses[i].r).to_degrees();
            if std::env::var("PP_DEBUG").is_ok_and(|c| case.name.starts_with(&c)) {
                let fs: Vec<_> = r
                    .faces
                    .iter()
                    .map(|f| format!("{:?}/{:.0}", f.face, f.area))
                    .collect();
                println!(
                    "f{i} {fs:?} quads {} rms {:.2} rot {e:.2}",
                    r.quads.len(),
                    r.rms_px
                );
            }
            rot.push(e);
            tr.push((p.t - case.poses[i].t).norm() * 1000.0);
        }
        let mut s = rot.clone();
        s.sort_by(|a, b| a.total_cmp(b));
        let mut t = tr.clone();
        t.sort_by(|a, b| a.total_cmp(b));
        let n = s.len();
        println!(
            "{:14} det {:2} rot med {:.3} mean {:.3} p90 {:.3} max {:.2} | trans med {:.2} mm",
            case.name,
            n,
            s[n / 2],
            s.iter().sum::<f64>() / n as f64,
            s[n * 9 / 10],
            s[n - 1],
            t[n / 2]
        );
        all.extend(s);
    }
    all.sort_by(|a, b| a.total_cmp(b));
    println!("ALL median {:.3}", all[all.len() / 2]);
}
