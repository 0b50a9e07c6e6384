//! Diagnostic for issue 14's spin tail (docs/measurements.md, Harder damage):
//! tracks one synthetic sequence (`PP_KIND`, default spin; `PP_SEED`) and
//! resmooths it with variants of the rotation prior, printing the rotation
//! errors from frame `PP_FROM` (default 38) on, the true and smoothed angular
//! accelerations, the smoothing started from the true poses, with the
//! detected faces' corners replaced by their true ones, and with every missed
//! face of at least `PP_INJECT` px² (default 500) added at its true corners:
//! `PP_SEED=2654435872 cargo run --release -p proxypose-solver --example spin_tail_diag`
#[path = "../tests/synth_seq/mod.rs"]
mod synth_seq;

use proxypose_solver::pose::{rotation_angle, Pose, Velocity};
use proxypose_solver::refine::{AccelLoss, SmoothOptions};
use proxypose_solver::track::TrackerOptions;
use synth_seq::{generate, Kind};

/// The angular acceleration at frame `n`, °/frame².
fn accel(p: &[Pose], n: usize) -> f64 {
    (Velocity::between(&p[n], &p[n + 1]).w - Velocity::between(&p[n - 1], &p[n]).w)
        .norm()
        .to_degrees()
}

fn main() {
    let seed: u64 = std::env::var("PP_SEED").map_or(2654435872, |v| v.parse().unwrap());
    let kind = Kind::HARD
        .iter()
        .copied()
        .find(|k| k.name() == std::env::var("PP_KIND").as_deref().unwrap_or("spin"))
        .unwrap();
    let from: usize = std::env::var("PP_FROM").map_or(38, |v| v.parse().unwrap());
    let s = generate(kind, seed);
    let base = TrackerOptions::default();
    let mut t = synth_seq::track(&s, base);
    let n = t.frames.len();
    print!("true accel deg/f^2:");
    for i in from..n - 1 {
        print!(" {:.2}", accel(&s.truth, i));
    }
    println!();
    let sm = base.smooth.unwrap();
    let variants: Vec<(&str, TrackerOptions)> = vec![
        ("default", base),
        (
            "huber_r=3",
            TrackerOptions {
                smooth: Some(SmoothOptions {
                    accel_loss_r: AccelLoss::Huber { scale: 3.0 },
                    ..sm
                }),
                ..base
            },
        ),
        (
            "min_scale=1",
            TrackerOptions {
                clean_prior_min_scale: 1.0,
                clean_prior_reference_px: 0.0,
                ..base
            },
        ),
        (
            "w_ar x3",
            TrackerOptions {
                smooth: Some(SmoothOptions {
                    w_ar: sm.w_ar * 3.0,
                    ..sm
                }),
                ..base
            },
        ),
        (
            "w_ar x0.3",
            TrackerOptions {
                smooth: Some(SmoothOptions {
                    w_ar: sm.w_ar * 0.3,
                    ..sm
                }),
                ..base
            },
        ),
    ];
    let mut variants = variants;
    for (name, w, lr, ml) in [
        ("w_ar x0.1", 0.1, 0.4, 10),
        ("w_ar x0.03", 0.03, 0.4, 10),
        ("run5 x0.4", 1.0, 0.4, 5),
        ("run5 x0.1", 1.0, 0.1, 5),
        ("run5 x0.01", 1.0, 0.01, 5),
    ] {
        variants.push((
            name,
            TrackerOptions {
                smooth: Some(SmoothOptions {
                    w_ar: sm.w_ar * w,
                    ..sm
                }),
                long_run_rot_accel_scale: lr,
                long_run_min_frames: ml,
                ..base
            },
        ));
    }
    for (name, o) in &variants {
        t.resmooth(o).unwrap();
        let p = t.poses();
        let r = t.smoothing(o, &[]).unwrap().unwrap();
        print!("{name:12} cost {:.3} err:", r.final_cost);
        for (q, truth) in p.iter().zip(&s.truth).skip(from) {
            print!(" {:.2}", rotation_angle(&q.r, &truth.r).to_degrees());
        }
        print!(" | accel:");
        for i in from..n - 1 {
            print!(" {:.2}", accel(&p, i));
        }
        println!();
    }
    // The same smoothing started from the true poses: a local minimum or the cost's?
    let mut tt = t.clone();
    for (f, p) in tt.frames.iter_mut().zip(&s.truth) {
        f.frame_pose = *p;
    }
    let r = tt.smoothing(&base, &[]).unwrap().unwrap();
    print!("from truth   cost {:.3} err:", r.final_cost);
    for i in from..n {
        print!(
            " {:.2}",
            rotation_angle(&r.poses[i].r, &s.truth[i].r).to_degrees()
        );
    }
    println!();
    // With every missed visible face of at least PP_INJECT px² added at its
    // true corners: what detecting the slivers could give.
    let min: f64 = std::env::var("PP_INJECT").map_or(500.0, |v| v.parse().unwrap());
    let mut ti = t.clone();
    for f in ti.frames.iter_mut().skip(1) {
        for (face, c) in proxypose_solver::visible_faces(&s.cube, &s.truth[f.index], &s.intrinsics)
        {
            let a = 0.5
                * (0..4)
                    .map(|j| c[j].perp(&c[(j + 1) % 4]))
                    .sum::<f64>()
                    .abs();
            if a >= min && !f.faces.iter().any(|o| o.face == face) {
                println!("  inject f{} {} {:.0}", f.index, face.label(), a);
                f.faces.push(proxypose_solver::frame::FaceObservation {
                    face,
                    color: face,
                    corners: c,
                    area: a,
                    refined: true,
                    clipped: [false; 4],
                });
            }
        }
    }
    ti.resmooth(&base).unwrap();
    // The tail's detected faces at their true (unnudged) corners instead.
    let mut te = t.clone();
    for f in te.frames.iter_mut().skip(from) {
        let truth = proxypose_solver::visible_faces(&s.cube, &s.truth[f.index], &s.intrinsics);
        for o in &mut f.faces {
            if let Some((_, c)) = truth.iter().find(|(face, _)| *face == o.face) {
                let d: f64 = (0..4)
                    .map(|j| (o.corners[j] - c[j]).norm())
                    .fold(0.0, f64::max);
                println!(
                    "  f{} {} max corner offset {:.2} px",
                    f.index,
                    o.face.label(),
                    d
                );
                o.corners = *c;
            }
        }
    }
    te.resmooth(&base).unwrap();
    for (label, t) in [("true corners", &te), ("injected    ", &ti)] {
        print!("{label} err:");
        for i in from..n {
            print!(
                " {:.2}",
                rotation_angle(&t.frames[i].pose.r, &s.truth[i].r).to_degrees()
            );
        }
        println!();
    }
}
