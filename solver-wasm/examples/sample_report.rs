//! Tracks every sample case in `../shared/data/cases` (decoded with the ffmpeg
//! command line) and prints the paper's metrics against ground truth:
//! `cargo run --release -p proxypose-solver --example sample_report [-- --no-smooth] [w_t=..]
//! [w_r=..] [w_at=..] [w_ar=..] [loss_at=l2|huber|cauchy] [acc_t=MM] [loss_ar=..] [acc_r=DEG]
//! [huber=PX] [cauchy=PX] [window=PX] [min_area=PX2] [register=0|1] [border=0|1]
//! [motion_prior=F] [threshold=RGB] [erosion=PX] [persistent=DEG]
//! [rot_std=DEG] [tail_std=DEG] [long_run=N]` (settings on top of the
//! default smoothing; `acc_t`, `acc_r` are the acceleration losses' scales in
//! mm/frame² and °/frame²).
#[path = "../tests/common/mod.rs"]
mod common;

use proxypose_solver::metrics::{evaluate, mask_excluding, EvalOptions, MM_PER_UNIT};
use proxypose_solver::refine::AccelLoss;
use proxypose_solver::track::TrackerOptions;

/// `old` with its kind (`l2`, `huber`, `cauchy`) and/or scale replaced; a
/// scale given to L2 makes it Huber.
fn accel_loss(old: AccelLoss, kind: Option<&str>, scale: Option<f64>) -> AccelLoss {
    let (old_kind, old_scale) = match old {
        AccelLoss::L2 => ("l2", None),
        AccelLoss::Huber { scale } => ("huber", Some(scale)),
        AccelLoss::Cauchy { scale } => ("cauchy", Some(scale)),
    };
    let kind = match kind {
        Some(k) => k,
        None if old_kind == "l2" => "huber",
        None => old_kind,
    };
    match (kind, scale.or(old_scale)) {
        ("l2", _) => AccelLoss::L2,
        ("huber", Some(scale)) => AccelLoss::Huber { scale },
        ("cauchy", Some(scale)) => AccelLoss::Cauchy { scale },
        _ => panic!("acceleration losses are l2, huber or cauchy, the latter two with a scale"),
    }
}

fn main() {
    let mut opts = TrackerOptions::default();
    for a in std::env::args().skip(1) {
        if a == "--no-smooth" {
            opts.smooth = None;
            continue;
        }
        let Some((k, v)) = a.split_once('=') else {
            panic!("unknown argument {a}");
        };
        let s = opts.smooth.get_or_insert_with(Default::default);
        match k {
            "loss_at" => {
                s.accel_loss_t = accel_loss(s.accel_loss_t, Some(v), None);
                continue;
            }
            "loss_ar" => {
                s.accel_loss_r = accel_loss(s.accel_loss_r, Some(v), None);
                continue;
            }
            _ => {}
        }
        let v: f64 = v.parse().expect("a number");
        match k {
            "w_t" => s.w_t = v,
            "w_r" => s.w_r = v,
            "w_at" => s.w_at = v,
            "w_ar" => s.w_ar = v,
            // Acceleration loss scales: translation in mm/frame² (scene units
            // are metres at frame 1's unit depth), rotation in °/frame².
            "acc_t" => s.accel_loss_t = accel_loss(s.accel_loss_t, None, Some(v / MM_PER_UNIT)),
            "acc_r" => s.accel_loss_r = accel_loss(s.accel_loss_r, None, Some(v)),
            "huber" => {
                s.loss = proxypose_solver::pnp::RobustLoss::Huber { scale_px: v };
            }
            "cauchy" => {
                s.loss = proxypose_solver::pnp::RobustLoss::Cauchy { scale_px: v };
            }
            "window" => opts.solve.detect.edge_window = v as usize,
            "min_area" => opts.solve.detect.min_area = v,
            "threshold" => opts.solve.detect.color_threshold = v,
            "erosion" => opts.max_color_erosion_px = v,
            "register" => opts.auto_register = v > 0.0,
            "border" => opts.solve.detect.border_corners = v > 0.0,
            "motion_prior" => opts.motion_prior_min_scale = v,
            "persistent" => opts.suspect_persistent_rot_std_deg = v,
            "rot_std" => opts.suspect_rot_std_deg = v,
            "long_run" => opts.long_run_min_frames = v as usize,
            "tail_std" => opts.suspect_tail_rot_std_deg = v,
            _ => panic!("unknown setting {k}"),
        }
    }
    let cases = common::load_cases();
    if cases.is_empty() {
        return;
    }
    println!(
        "{:14} {:>7} {:>7} {:>7} {:>7} {:>7} {:>6} {:>6} {:>5}",
        "case", "ATE mm", "ARE deg", "RPEt mm", "RPEr deg", "2D px", "max deg", ">5deg", "susp"
    );
    let mut sums = [0.0; 5];
    for case in &cases {
        let frames = common::decode(&case.video, case.intrinsics.width, case.intrinsics.height);
        let r = common::pushed(case, &frames, opts).finish().unwrap();
        let m = evaluate(
            &r.poses(),
            &case.poses,
            &case.intrinsics,
            &EvalOptions {
                mask: Some(mask_excluding(case.poses.len(), &[]).unwrap()),
                ..Default::default()
            },
        )
        .unwrap();
        let suspect = r.frames.iter().filter(|f| f.suspect).count();
        if std::env::var("PP_CAL").is_ok() {
            println!(
                "  calibration {:?} silhouette {:.3}",
                r.registration_px, r.silhouette_shift_px
            );
        }
        let bad_suspect = m
            .per_frame
            .iter()
            .zip(&r.frames)
            .filter(|(e, f)| e.rot_deg.unwrap_or(0.0) > 2.0 && !f.suspect)
            .count();
        let false_alarm = m
            .per_frame
            .iter()
            .zip(&r.frames)
            .filter(|(e, f)| e.rot_deg.unwrap_or(0.0) < 1.0 && f.suspect)
            .count();
        let above2 = m
            .per_frame
            .iter()
            .filter(|e| e.rot_deg.unwrap_or(0.0) > 2.0)
            .count();
        if std::env::var("PP_SUSP").is_ok() {
            println!(
                "  suspects {suspect}: frames >2deg {above2}, unflagged of them {bad_suspect}, flagged with <1deg {false_alarm}, residual persistence {:.2}",
                r.residual_persistence()
            );
        }
        // The per-case targets, in the order of the columns.
        let misses: String = [
            (m.ate_mm > 5.0, 'A'),
            (m.are_deg > 1.0, 'R'),
            (m.rpe_t_mm > 3.0, 't'),
            (m.rpe_r_deg > 0.3, 'r'),
            (m.dist_2d_px > 1.0, '2'),
            (m.max_rot_err_deg >= 5.0, 'M'),
        ]
        .iter()
        .filter_map(|&(miss, c)| miss.then_some(c))
        .collect();
        println!(
            "{:14} {:7.2} {:7.3} {:7.2} {:7.3} {:7.3} {:6.2} {:6.3} {:2}/{:<2} unflagged>2deg {} missed [{}]",
            case.name,
            m.ate_mm,
            m.are_deg,
            m.rpe_t_mm,
            m.rpe_r_deg,
            m.dist_2d_px,
            m.max_rot_err_deg,
            m.frac_rot_above,
            suspect,
            r.frames.len(),
            bad_suspect,
            misses
        );
        for (s, v) in
            sums.iter_mut()
                .zip([m.ate_mm, m.are_deg, m.rpe_t_mm, m.rpe_r_deg, m.dist_2d_px])
        {
            *s += v / cases.len() as f64;
        }
        if std::env::var("PP_DEBUG").is_ok_and(|c| case.name.starts_with(&c)) {
            for (e, f) in m.per_frame.iter().zip(&r.frames) {
                println!(
                    "  f{:02} {:?} faces {} rms {:.2} std {:.2} fstd {:.2} rot {:.2} perframe {:.2} t {:.1}mm dt {:+.1},{:+.1},{:+.1}mm z {:.3} susp {} rematch {}",
                    f.index,
                    f.status,
                    f.faces.len(),
                    f.rms_px,
                    f.rot_std_deg,
                    f.frame_rot_std_deg,
                    e.rot_deg.unwrap_or(f64::NAN),
                    proxypose_solver::pose::rotation_angle(&f.frame_pose.r, &case.poses[f.index].r).to_degrees(),
                    e.trans.unwrap_or(f64::NAN) * 1000.0,
                    (f.pose.t.x - case.poses[f.index].t.x) * 1000.0,
                    (f.pose.t.y - case.poses[f.index].t.y) * 1000.0,
                    (f.pose.t.z - case.poses[f.index].t.z) * 1000.0,
                    case.poses[f.index].t.z,
                    f.suspect,
                    f.rematched
                );
            }
        }
    }
    println!(
        "{:14} {:7.2} {:7.3} {:7.2} {:7.3} {:7.3}",
        "mean", sums[0], sums[1], sums[2], sums[3], sums[4]
    );
}
