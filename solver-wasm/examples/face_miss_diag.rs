//! Developer diagnostic for single-face runs: first the mean rotation error
//! of the smoothing started from the track and from ground truth (the same
//! means a global minimum); then per frame the true angular velocity and
//! acceleration, the smoothed track's acceleration (°/frame²), the smoothed
//! and per-frame rotation errors, the faces ground truth shows (area px²,
//! detected area in brackets) and, for each visible face not used, what the
//! detector saw: its quad at a 50 px² minimum area (`<..>`), the quad the
//! tracker's detector gave (`<DET ..>`, then dropped by the solver), the
//! vertices Douglas–Peucker leaves at the detector's four tolerances (`dp`)
//! and the colour's largest component:
//! `PP_CASES=cases-hard cargo run --release -p proxypose-solver --example face_miss_diag -- CASE`
#[path = "../tests/common/mod.rs"]
mod common;

use proxypose_solver::detect::contour::{components, ComponentScratch};
use proxypose_solver::detect::polygon::signed_area;
use proxypose_solver::detect::segment::segment;
use proxypose_solver::matching::{is_front_facing, project_faces};
use proxypose_solver::metrics::align;
use proxypose_solver::pose::rotation_angle;
use proxypose_solver::track::TrackerOptions;
use proxypose_solver::Face;

fn main() {
    let name = std::env::args().nth(1).unwrap_or_else(|| "flicker".into());
    let opts = TrackerOptions::default();
    for (case, frames, t) in common::pushed_cases(&name, opts) {
        let case = &case;
        let det = t.detector().clone();
        let r = t.finish().unwrap();
        {
            let o = r.noise_scaled_smooth_options(opts.smooth.unwrap(), &opts);
            let corr = r.correspondences();
            let kk = r.video_intrinsics();
            let s0 = proxypose_solver::refine::smooth_track(&corr, &r.poses(), &kk, &o).unwrap();
            let s1 = proxypose_solver::refine::smooth_track(&corr, &case.poses, &kk, &o).unwrap();
            let m = |p: &[proxypose_solver::Pose]| {
                let a = align(p, &case.poses).unwrap().poses;
                a.iter()
                    .zip(&case.poses)
                    .map(|(x, g)| rotation_angle(&x.r, &g.r).to_degrees())
                    .sum::<f64>()
                    / a.len() as f64
            };
            println!("from track: cost {:.3} ARE {:.3}; from GT: cost {:.3} ARE {:.3}; GT itself cost? ARE {:.3}", s0.final_cost, m(&s0.poses), s1.final_cost, m(&s1.poses), m(&case.poses));
        }
        let k = case.intrinsics;
        let sm = align(&r.poses(), &case.poses).unwrap().poses;
        let pf_poses: Vec<_> = r.frames.iter().map(|f| f.frame_pose).collect();
        let pf = align(&pf_poses, &case.poses).unwrap().poses;
        let mut labels = Vec::new();
        let mut cc = ComponentScratch::default();
        for (i, f) in r.frames.iter().enumerate() {
            let g = &case.poses[i];
            let proj = project_faces(&case.cube, g, &k);
            let mut vis = String::new();
            let mut missing = Vec::new();
            for face in Face::ALL {
                if let Some(c) = proj[face.index()] {
                    if is_front_facing(&case.cube, g, face) {
                        let a = signed_area(&c).abs();
                        let d = f.faces.iter().find(|o| o.face == face);
                        vis += &format!(
                            " {:?}:{:.0}{}",
                            face,
                            a,
                            d.map_or("(-)".to_string(), |o| format!("({:.0})", o.area))
                        );
                        if d.is_none() && a > 30.0 {
                            missing.push((face, a));
                        }
                    }
                }
            }
            let acc = |p: &[proxypose_solver::Pose]| {
                if i == 0 || i + 1 >= p.len() {
                    return 0.0;
                }
                let a = proxypose_solver::pose::so3_log(&(p[i + 1].r * p[i].r.transpose()));
                let b = proxypose_solver::pose::so3_log(&(p[i].r * p[i - 1].r.transpose()));
                (a - b).norm().to_degrees()
            };
            let vel = if i + 1 < case.poses.len() {
                rotation_angle(&case.poses[i + 1].r, &g.r).to_degrees()
            } else {
                0.0
            };
            print!(
                "gv {:.2} ga {:.3} sa {:.3} ",
                vel,
                acc(&case.poses),
                acc(&sm)
            );
            let es = rotation_angle(&sm[i].r, &g.r).to_degrees();
            let ep = rotation_angle(&pf[i].r, &g.r).to_degrees();
            let mut extra = String::new();
            if !missing.is_empty() {
                let fr = frames[i].as_frame();
                let mut d2 = det.clone();
                d2.options.min_area = 50.0;
                for q in d2.detect(&fr) {
                    if missing.iter().any(|m| m.0 == q.color) {
                        extra += &format!(
                            " <{:?} {:.0} ref{} rms{:.2}>",
                            q.color, q.area, q.refined, q.edge_rms
                        );
                    }
                }
                for q in det.clone().detect(&fr) {
                    if missing.iter().any(|m| m.0 == q.color) {
                        extra += &format!(" <DET {:?} {:.0}>", q.color, q.area);
                    }
                }
                if let Some(roi) = segment(
                    &fr,
                    &det.options.colors,
                    det.options.color_threshold,
                    &mut labels,
                ) {
                    let comps = components(&labels, k.width as usize, roi, &mut cc);
                    for (face, _) in &missing {
                        // colour index: the colour that shows this face
                        let best = comps
                            .iter()
                            .filter(|c| usize::from(c.label) - 1 == face.index())
                            .max_by_key(|c| c.pixels);
                        let n = comps
                            .iter()
                            .filter(|c| usize::from(c.label) - 1 == face.index())
                            .count();
                        if let Some(c) = best {
                            let mut contour = Vec::new();
                            proxypose_solver::detect::contour::trace_outer(
                                &labels,
                                k.width as usize,
                                k.height as usize,
                                c.start,
                                &mut contour,
                            );
                            let per = proxypose_solver::detect::polygon::perimeter(&contour);
                            let mut vs = String::new();
                            for sc in [1.0, 1.5, 2.0, 2.5] {
                                let idx = proxypose_solver::detect::polygon::approx_closed(
                                    &contour,
                                    0.02 * sc * per,
                                );
                                vs += &format!("{},", idx.len());
                            }
                            extra += &format!(
                                " dp[{}] border{} carea{:.0}",
                                vs,
                                c.touches_border(k.width as usize, k.height as usize),
                                signed_area(&contour).abs()
                            );
                            extra += &format!(
                                " [{:?} comps {} max {}px box {}x{}]",
                                face,
                                n,
                                c.pixels,
                                c.bbox.x1 - c.bbox.x0 + 1,
                                c.bbox.y1 - c.bbox.y0 + 1
                            );
                        } else {
                            extra += &format!(" [{:?} none]", face);
                        }
                    }
                }
            }
            println!(
                "{:3} {:?} n{} sm {:.2} pf {:.2} std {:.2}{}{} |{}{}",
                i,
                f.status,
                f.faces.len(),
                es,
                ep,
                f.rot_std_deg,
                if f.suspect { " S" } else { "" },
                if f.rematched { " R" } else { "" },
                vis,
                extra
            );
        }
    }
}
