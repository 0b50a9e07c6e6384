//! Developer diagnostic: outward offsets (px) of fitted edge lines against
//! ground truth on the sample cases, by face area and edge kind (S silhouette,
//! I internal; mean/median(count)):
//! `cargo run --release -p proxypose-solver --example edge_bias_cases [-- CASE]`.
//! Env: `CAL=1` applies the tracker's frame-1 silhouette correction (else none),
//! `PP_EDGES=1` prints every edge (with the face beyond it and the line's
//! scanline RMS), `PP_CORNERS=1` every face's corner errors.
#[path = "../tests/common/mod.rs"]
mod common;

use proxypose_solver::detect::{DetectOptions, Detector};
use proxypose_solver::matching::project_faces;
use proxypose_solver::track::{Tracker, TrackerOptions};

fn main() {
    let edges = [0.0, 600.0, 900.0, 1200.0, 1600.0, 2200.0, 3000.0, 1e9];
    let only = std::env::args().nth(1);
    for case in common::load_cases() {
        if only
            .as_ref()
            .is_some_and(|o| !case.name.starts_with(o.as_str()))
        {
            continue;
        }
        let frames = common::decode(&case.video, case.intrinsics.width, case.intrinsics.height);
        let mut t = Tracker::new(
            case.intrinsics,
            case.cube,
            Some(case.query),
            TrackerOptions::default(),
        )
        .unwrap();
        t.push(&frames[0].as_frame()).unwrap();
        let reg = t.registration();
        let mut k = case.intrinsics;
        k.cx += reg[0];
        k.cy += reg[1];
        let mut opts = DetectOptions::default();
        if std::env::var("CAL").is_ok() {
            // The tracker's corrected detector (see Tracker::calibrate).
            let mut d0 = Detector::new(opts).unwrap();
            let areas: Vec<f64> = d0
                .detect(&frames[0].as_frame())
                .iter()
                .filter(|q| q.refined && q.area > 800.0)
                .map(|q| q.area)
                .collect();
            let r = t.clone().finish().unwrap();
            opts.silhouette_shift_px = r.silhouette_shift_px;
            opts.silhouette_ref_area = areas.iter().sum::<f64>() / areas.len().max(1) as f64;
        }
        let mut det = Detector::new(opts).unwrap();
        // [bucket][sil] -> values
        let mut b: Vec<[Vec<f64>; 2]> = vec![[Vec::new(), Vec::new()]; edges.len() - 1];
        for (i, f) in frames.iter().enumerate() {
            let proj = project_faces(&case.cube, &case.poses[i], &k);
            for q in det.detect(&f.as_frame()) {
                let (Some(lines), Some(p)) = (q.lines, proj[q.color.index()]) else {
                    continue;
                };
                if std::env::var("PP_CORNERS").is_ok() {
                    let c = p.iter().fold(nalgebra::Vector2::zeros(), |a, b| a + b) / 4.0;
                    let mut s = format!("  f{i:02} {:?} area {:.0} corners", q.color, q.area);
                    for qc in &q.corners {
                        let (d, g) = p
                            .iter()
                            .map(|g| ((g - qc).norm(), *g))
                            .min_by(|a, b| a.0.total_cmp(&b.0))
                            .unwrap();
                        s += &format!(" {:+.2}({:.2})", (qc - g).dot(&(g - c).normalize()), d);
                    }
                    s += " lines";
                    for l in &lines {
                        s += &format!(" {}{}", l.samples, if l.silhouette { "s" } else { "i" });
                    }
                    println!("{s}");
                }
                for (j, l) in lines.iter().enumerate() {
                    if l.samples < 8 {
                        continue;
                    }
                    let mid = (q.corners[j] + q.corners[(j + 1) % 4]) / 2.0;
                    let (dist, m, eidx) = (0..4)
                        .map(|e| {
                            let m = (p[e] + p[(e + 1) % 4]) / 2.0;
                            ((m - mid).norm(), m, e)
                        })
                        .min_by(|a, b| a.0.total_cmp(&b.0))
                        .unwrap();
                    if dist > 4.0 {
                        continue;
                    }
                    let e = l.offset - l.normal.dot(&m);
                    let bk = edges
                        .windows(2)
                        .position(|w| q.area >= w[0] && q.area < w[1])
                        .unwrap();
                    b[bk][usize::from(l.silhouette)].push(e);
                    let fv = q.color.vertices();
                    let (va, vb) = (fv[eidx], fv[(eidx + 1) % 4]);
                    let other = proxypose_solver::cube::Face::ALL
                        .iter()
                        .find(|f| {
                            **f != q.color
                                && f.vertices().contains(&va)
                                && f.vertices().contains(&vb)
                        })
                        .unwrap();
                    if std::env::var("PP_EDGES").is_ok() {
                        println!("  f{i:02} {:?}|{:?} area {:.0} sil {} e {:+.3} n {} normal {:+.2},{:+.2} rms {:.2}", q.color, other, q.area, l.silhouette, e, l.samples, l.normal.x, l.normal.y, l.rms);
                    }
                }
            }
        }
        print!("{:13}", case.name);
        for (bi, v) in b.iter().enumerate() {
            let st = |x: &Vec<f64>| {
                if x.is_empty() {
                    "      -     ".to_string()
                } else {
                    let mut s = x.clone();
                    s.sort_by(|a, b| a.total_cmp(b));
                    format!(
                        "{:+.2}/{:+.2}({:3})",
                        x.iter().sum::<f64>() / x.len() as f64,
                        s[s.len() / 2],
                        x.len()
                    )
                }
            };
            print!(" | <{:5.0} S {} I {}", edges[bi + 1], st(&v[1]), st(&v[0]));
        }
        println!();
    }
}
