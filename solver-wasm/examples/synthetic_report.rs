//! Tracks many seeded random proxy sequences (tests/synth_seq: the sample
//! kinds plus a far-receding one) with the default tracker and prints the
//! paper's metrics per kind and overall, how many frames are beyond 2° and 5°,
//! how many sequences have a catastrophic frame (> 10°: a flip or a wrong face
//! assignment), and how many frames beyond 2° were left unflagged:
//! `cargo run --release -p proxypose-solver --example synthetic_report -- [--n N] [--seed S]
//! [--set sample|hard] [--kind K] [--threads T] [--worst W] [--no-smooth]
//! [--no-border-corners] [--motion-prior F] [--threshold RGB] [--erosion PX]
//! [--lone-jump F]`: `--set
//! hard` runs the harder damage kinds (ringing, bleed, wobble, flicker, spin,
//! motion-blur, partial, lowres, long), the default the sample kinds (clean,
//! soft, diffusion, fast, dropout, slow, far); `--kind` keeps one of the set.
//! `PP_DEBUG=I` prints the per-frame errors of sequence index `I`, with
//! `PP_QUADS=F,G,..` what the default detector finds in those frames, and with
//! `PP_DUMP=DIR` those frames as PPM images in `DIR`. `--threshold` is the
//! detector's colour threshold, `--erosion` the tracker's
//! `max_color_erosion_px` (0: the threshold stays as given), `--lone-jump`
//! its `max_lone_face_jump` (0: off), `--long-run` its `long_run_min_frames`,
//! `--persistent` its `suspect_persistent_rot_std_deg` (0: off).
#[path = "../tests/synth_seq/mod.rs"]
mod synth_seq;

use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;

use proxypose_solver::metrics::{evaluate, EvalOptions, Metrics};
use proxypose_solver::pose::rotation_angle;
use proxypose_solver::track::{TrackResult, TrackerOptions};
use proxypose_solver::visible_faces;
use synth_seq::{generate, spec_in, Kind};

#[derive(Clone)]
struct Outcome {
    index: usize,
    kind: Kind,
    seed: u64,
    params: synth_seq::Params,
    dropped: Vec<usize>,
    metrics: Metrics,
    track: TrackResult,
    truth: Vec<proxypose_solver::Pose>,
}

fn run_one(index: usize, base: u64, kinds: &[Kind], opts: &TrackerOptions) -> Outcome {
    let (kind, seed) = spec_in(kinds, base, index);
    let s = generate(kind, seed);
    let track = synth_seq::track(&s, *opts);
    let metrics = evaluate(
        &track.poses(),
        &s.truth,
        &s.intrinsics,
        &EvalOptions::default(),
    )
    .unwrap();
    Outcome {
        index,
        kind,
        seed,
        params: s.params,
        dropped: s.dropped,
        metrics,
        track,
        truth: s.truth,
    }
}

/// Sums over a group of sequences.
#[derive(Default)]
struct Tally {
    seqs: usize,
    means: [f64; 5],
    frames: usize,
    above5: usize,
    above2: usize,
    above2_flagged: usize,
    above3_unflagged: usize,
    below1_flagged: usize,
    catastrophic: usize,
    worst: f64,
}

impl Tally {
    fn add(&mut self, o: &Outcome) {
        let m = &o.metrics;
        self.seqs += 1;
        for (s, v) in
            self.means
                .iter_mut()
                .zip([m.ate_mm, m.are_deg, m.rpe_t_mm, m.rpe_r_deg, m.dist_2d_px])
        {
            *s += v;
        }
        for (e, f) in m.per_frame.iter().zip(&o.track.frames) {
            let r = e.rot_deg.unwrap_or(0.0);
            self.frames += 1;
            self.above5 += usize::from(r > 5.0);
            if r > 2.0 {
                self.above2 += 1;
                self.above2_flagged += usize::from(f.suspect);
            }
            self.above3_unflagged += usize::from(r > 3.0 && !f.suspect);
            self.below1_flagged += usize::from(r < 1.0 && f.suspect);
        }
        self.catastrophic += usize::from(m.max_rot_err_deg > 10.0);
        self.worst = self.worst.max(m.max_rot_err_deg);
    }

    fn print(&self, name: &str) {
        let n = self.seqs.max(1) as f64;
        let f = self.frames.max(1) as f64;
        println!(
            "{:10} {:4} {:7.2} {:7.3} {:7.2} {:7.3} {:7.3} {:6.2}% {:6.2}% {:5} {:8.2} {:>9} {:>8} {:>9}",
            name,
            self.seqs,
            self.means[0] / n,
            self.means[1] / n,
            self.means[2] / n,
            self.means[3] / n,
            self.means[4] / n,
            100.0 * self.above5 as f64 / f,
            100.0 * self.above2 as f64 / f,
            self.catastrophic,
            self.worst,
            format!("{}/{}", self.above2_flagged, self.above2),
            self.below1_flagged,
            self.above3_unflagged,
        );
    }
}

fn main() {
    let mut n = 70usize;
    let mut base = 1u64;
    let mut kind: Option<Kind> = None;
    let mut kinds: &[Kind] = &Kind::ALL;
    let mut threads = 2usize;
    let mut worst = 10usize;
    let mut opts = TrackerOptions::default();
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        let mut val = || args.next().unwrap_or_else(|| panic!("{a} needs a value"));
        match a.as_str() {
            "--n" => n = val().parse().expect("a count"),
            "--seed" => base = val().parse().expect("a seed"),
            "--kind" => kind = Some(Kind::parse(&val()).expect("a kind")),
            "--set" => {
                kinds = match val().as_str() {
                    "sample" => &Kind::ALL,
                    "hard" => &Kind::HARD,
                    s => panic!("--set is sample or hard, not {s}"),
                }
            }
            "--threads" => threads = val().parse().expect("a count"),
            "--worst" => worst = val().parse().expect("a count"),
            "--no-smooth" => opts.smooth = None,
            "--no-border-corners" => opts.solve.detect.border_corners = false,
            "--threshold" => opts.solve.detect.color_threshold = val().parse().expect("a distance"),
            "--erosion" => opts.max_color_erosion_px = val().parse().expect("px"),
            "--lone-jump" => opts.max_lone_face_jump = val().parse().expect("a fraction"),
            "--long-run" => opts.long_run_min_frames = val().parse().expect("a count"),
            "--persistent" => opts.suspect_persistent_rot_std_deg = val().parse().expect("degrees"),
            "--motion-prior" => opts.motion_prior_min_scale = val().parse().expect("a factor"),
            _ => panic!("unknown argument {a}"),
        }
    }
    // Indices are those of the full run, so a filtered run shows the same sequences.
    let todo: Vec<usize> = (0..n)
        .filter(|&i| kind.is_none_or(|k| spec_in(kinds, base, i).0 == k))
        .collect();
    let next = AtomicUsize::new(0);
    let done = Mutex::new(Vec::new());
    let start = std::time::Instant::now();
    std::thread::scope(|s| {
        for _ in 0..threads.max(1) {
            s.spawn(|| loop {
                let j = next.fetch_add(1, Ordering::Relaxed);
                let Some(&i) = todo.get(j) else { break };
                let o = run_one(i, base, kinds, &opts);
                done.lock().unwrap().push(o);
            });
        }
    });
    let mut outs = done.into_inner().unwrap();
    outs.sort_by_key(|o| o.index);

    println!(
        "{:10} {:>4} {:>7} {:>7} {:>7} {:>7} {:>7} {:>7} {:>7} {:>5} {:>8} {:>9} {:>8} {:>9}",
        "kind",
        "seqs",
        "ATE mm",
        "ARE deg",
        "RPEt mm",
        "RPEr deg",
        "2D px",
        ">5deg",
        ">2deg",
        ">10°",
        "max deg",
        "flag>2deg",
        "flag<1deg",
        ">3° unfl."
    );
    let mut all = Tally::default();
    for &k in kinds {
        let mut t = Tally::default();
        for o in outs.iter().filter(|o| o.kind == k) {
            t.add(o);
            all.add(o);
        }
        if t.seqs > 0 {
            t.print(k.name());
        }
    }
    all.print("all");
    println!(
        "({} sequences in {:.1} s; '>10°' counts sequences, 'flag>2deg' frames beyond 2° flagged suspect, 'flag<1deg' frames within 1° flagged, '>3° unfl.' frames beyond 3° not flagged)",
        outs.len(),
        start.elapsed().as_secs_f64()
    );

    if let Ok(path) = std::env::var("PP_FRAMES") {
        write_frames(&path, &outs);
    }

    let mut by_err: Vec<&Outcome> = outs.iter().collect();
    by_err.sort_by(|a, b| {
        b.metrics
            .max_rot_err_deg
            .total_cmp(&a.metrics.max_rot_err_deg)
    });
    println!("worst sequences:");
    for o in by_err.iter().take(worst) {
        let m = &o.metrics;
        let (wf, _) = m
            .per_frame
            .iter()
            .map(|e| (e.index, e.rot_deg.unwrap_or(0.0)))
            .max_by(|a, b| a.1.total_cmp(&b.1))
            .unwrap();
        let p = &o.params;
        println!(
            "  #{:<3} {:9} seed {:<10} max {:6.2} deg at f{:02} ({} faces) ARE {:.3} ATE {:.2} | speed {:.1} z_end {:.2} blur {:.2} noise {:.1} drift {:.0} jitter {:.2} wobble {:.2} dropped {:?}",
            o.index,
            o.kind.name(),
            o.seed,
            m.max_rot_err_deg,
            wf,
            o.track.frames[wf].faces.len(),
            m.are_deg,
            m.ate_mm,
            p.speed_deg,
            p.z_end,
            p.blur,
            p.noise,
            p.face_drift,
            p.jitter_deg,
            p.wobble_px,
            o.dropped,
        );
    }

    if let Some(i) = std::env::var("PP_DEBUG")
        .ok()
        .and_then(|v| v.parse::<usize>().ok())
    {
        // A kind filter may have left it out: then run it alone.
        let o = match outs.iter().find(|o| o.index == i) {
            Some(o) => o.clone(),
            None => run_one(i, base, kinds, &opts),
        };
        println!("sequence #{i} ({}, seed {}):", o.kind.name(), o.seed);
        let s = generate(o.kind, o.seed);
        for (e, f) in o.metrics.per_frame.iter().zip(&o.track.frames) {
            // What the true pose shows: every front face with its area.
            let truth: Vec<String> = visible_faces(&s.cube, &s.truth[f.index], &s.intrinsics)
                .iter()
                .map(|(face, c)| {
                    let a = 0.5
                        * (0..4)
                            .map(|j| c[j].perp(&c[(j + 1) % 4]))
                            .sum::<f64>()
                            .abs();
                    format!("{}:{:.0}", face.label(), a)
                })
                .collect();
            if std::env::var("PP_QUADS")
                .is_ok_and(|v| v.split(',').any(|x| x == f.index.to_string()))
            {
                if let Ok(dir) = std::env::var("PP_DUMP") {
                    // The frame as a PPM, to look at what the detector saw.
                    let img = &s.frames[f.index];
                    let mut out = format!("P6\n{} {}\n255\n", img.width, img.height).into_bytes();
                    out.extend_from_slice(&img.data);
                    std::fs::write(format!("{dir}/f{:02}.ppm", f.index), out).unwrap();
                }
                let mut d = proxypose_solver::Detector::new(Default::default()).unwrap();
                for q in d.detect(&s.frames[f.index].as_frame()) {
                    println!(
                        "    quad {} area {:.0} px {} refined {} edge_rms {:.2} corners {:?}",
                        q.color.label(),
                        q.area,
                        q.pixels,
                        q.refined,
                        q.edge_rms,
                        q.corners
                            .map(|c| [(c.x * 10.0).round() / 10.0, (c.y * 10.0).round() / 10.0])
                    );
                }
                for (face, c) in visible_faces(&s.cube, &s.truth[f.index], &s.intrinsics) {
                    println!(
                        "    true {} corners {:?}",
                        face.label(),
                        c.map(|c| [(c.x * 10.0).round() / 10.0, (c.y * 10.0).round() / 10.0])
                    );
                }
            }
            let per_frame = rotation_angle(&f.frame_pose.r, &s.truth[f.index].r).to_degrees();
            let faces: Vec<String> = f
                .faces
                .iter()
                .map(|x| format!("{}:{:.0}", x.face.label(), x.area))
                .collect();
            println!(
                "  f{:02} {:?} faces [{}] truth [{}] rms {:.2} std {:.2} fstd {:.2} rot {:.2} perframe {:.2} t {:.1}mm susp {} rematch {}",
                f.index,
                f.status,
                faces.join(" "),
                truth.join(" "),
                f.rms_px,
                f.rot_std_deg,
                f.frame_rot_std_deg,
                e.rot_deg.unwrap_or(f64::NAN),
                per_frame,
                e.trans.unwrap_or(f64::NAN) * 1000.0,
                f.suspect,
                f.rematched
            );
        }
    }
}

/// Every frame of every sequence as a CSV row, to study the suspect flag
/// offline: the frame's errors, uncertainties and fit, and the correlation of
/// its corner residuals with the previous frame's
/// (`TrackResult::residual_correlations`), near 0 for independent noise and
/// near 1 for a slow non-rigid wobble.
fn write_frames(path: &str, outs: &[Outcome]) {
    use std::fmt::Write;
    let mut csv =
        String::from("index,kind,frame,status,faces,rms,std,fstd,err,perframe,suspect,lag1\n");
    for o in outs {
        let t = &o.track;
        let lag1 = t.residual_correlations();
        for (i, (e, f)) in o.metrics.per_frame.iter().zip(&t.frames).enumerate() {
            let per_frame = rotation_angle(&f.frame_pose.r, &o.truth[f.index].r).to_degrees();
            writeln!(
                csv,
                "{},{},{},{:?},{},{:.4},{:.4},{:.4},{:.4},{:.4},{},{:.4}",
                o.index,
                o.kind.name(),
                f.index,
                f.status,
                f.faces.len(),
                f.rms_px,
                f.rot_std_deg,
                f.frame_rot_std_deg,
                e.rot_deg.unwrap_or(f64::NAN),
                per_frame,
                f.suspect,
                lag1[i].unwrap_or(f64::NAN),
            )
            .unwrap();
        }
    }
    std::fs::write(path, csv).unwrap();
}
