//! Developer bound for faces cut by the image border: the track's own
//! smoothing (`base`), then the same smoothing given, for every visible face
//! of at least 1,000 px² the track did not use and the border cuts, its
//! vertices that ground truth projects `MARGIN` px (default 3) inside the
//! image: exact (`gt-corners`, what no detector can beat) or the nearest
//! contour-polygon vertex within 4 px (`coarse`):
//! `PP_CASES=cases-hard cargo run --release -p proxypose-solver --example border_bound -- CASE [MARGIN]`
//! The track is made without border-cut faces (`DetectOptions::border_corners`
//! off), so that the bound is of what they add.
#[path = "../tests/common/mod.rs"]
mod common;

use nalgebra::Vector2;
use proxypose_solver::detect::contour::{components, trace_outer, ComponentScratch};
use proxypose_solver::detect::polygon::approx_closed;
use proxypose_solver::detect::segment::segment;
use proxypose_solver::matching::is_front_facing;
use proxypose_solver::metrics::{evaluate, EvalOptions};
use proxypose_solver::pnp::Correspondence;
use proxypose_solver::track::TrackerOptions;
use proxypose_solver::Face;

fn main() {
    let name = std::env::args().nth(1).unwrap_or_else(|| "wobble".into());
    let margin: f64 = std::env::args().nth(2).map_or(3.0, |s| s.parse().unwrap());
    let mut opts = TrackerOptions::default();
    // The bound is of the track without border-cut faces.
    opts.solve.detect.border_corners = false;
    for (case, frames, t) in common::pushed_cases(&name, opts) {
        let case = &case;
        let det = t.detector().clone();
        let r = t.finish().unwrap();
        let o = r.noise_scaled_smooth_options(opts.smooth.unwrap(), &opts);
        let kk = r.video_intrinsics();
        let (w, h) = (kk.width as f64, kk.height as f64);
        let base = r.correspondences();
        let score = |corr: &Vec<Vec<Correspondence>>, label: &str| {
            let s = proxypose_solver::refine::smooth_track(corr, &r.poses(), &kk, &o).unwrap();
            let m = evaluate(
                &s.poses,
                &case.poses,
                &case.intrinsics,
                &EvalOptions::default(),
            )
            .unwrap();
            println!(
                "{label:10} ATE {:.2} ARE {:.3} RPEr {:.3} 2D {:.3} max {:.2}",
                m.ate_mm, m.are_deg, m.rpe_r_deg, m.dist_2d_px, m.max_rot_err_deg
            );
        };
        score(&base, "base");
        let mut a = base.clone();
        let mut b = base.clone();
        let mut labels = Vec::new();
        let mut cc = ComponentScratch::default();
        let mut contour = Vec::new();
        let inside = |p: &Vector2<f64>| {
            p.x >= margin && p.y >= margin && p.x <= w - 1.0 - margin && p.y <= h - 1.0 - margin
        };
        for (i, f) in r.frames.iter().enumerate() {
            let g = &case.poses[i];
            let fr = frames[i].as_frame();
            let roi = segment(
                &fr,
                &det.options.colors,
                det.options.color_threshold,
                &mut labels,
            );
            let comps = roi
                .map(|roi| components(&labels, kk.width as usize, roi, &mut cc))
                .unwrap_or_default();
            for face in Face::ALL {
                if f.faces.iter().any(|o| o.face == face) || !is_front_facing(&case.cube, g, face) {
                    continue;
                }
                let vs = case.cube.face_corners(face);
                let proj: Vec<_> = vs.iter().map(|v| kk.project(&g.apply(v))).collect();
                let area = proxypose_solver::detect::polygon::signed_area(&proj).abs();
                if area < 1000.0 {
                    continue;
                }
                let any_out = proj.iter().any(|p| !inside(p));
                if !any_out {
                    continue;
                }
                for (v, p) in vs.iter().zip(&proj) {
                    if inside(p) {
                        a[i].push(Correspondence {
                            object: *v,
                            image: *p,
                            weight: 1.0,
                        });
                    }
                }
                // B: the colour component of this face's colour (identity palette)
                let Some(c) = comps
                    .iter()
                    .filter(|c| usize::from(c.label) - 1 == face.index())
                    .max_by_key(|c| c.pixels)
                else {
                    continue;
                };
                if !c.touches_border(kk.width as usize, kk.height as usize) {
                    continue;
                }
                trace_outer(
                    &labels,
                    kk.width as usize,
                    kk.height as usize,
                    c.start,
                    &mut contour,
                );
                let per = proxypose_solver::detect::polygon::perimeter(&contour);
                let idx = approx_closed(&contour, 0.01 * per);
                let mut used = String::new();
                for (v, p) in vs.iter().zip(&proj) {
                    if !inside(p) {
                        continue;
                    }
                    if let Some(q) = idx
                        .iter()
                        .map(|&k| contour[k])
                        .filter(|q| inside(q))
                        .min_by(|x, y| (x - p).norm().total_cmp(&(y - p).norm()))
                    {
                        let d = (q - p).norm();
                        if d < 4.0 {
                            b[i].push(Correspondence {
                                object: *v,
                                image: q,
                                weight: 1.0,
                            });
                            used += &format!(" {:.2}", d);
                        }
                    }
                }
                println!("frame {i} {face:?} dp {} used [{used}]", idx.len());
            }
        }
        score(&a, "gt-corners");
        score(&b, "coarse");
    }
}
