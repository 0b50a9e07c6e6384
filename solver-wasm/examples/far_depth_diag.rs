//! Diagnostic for a synthetic track's depth (docs/measurements.md, Harder
//! damage, "Small faces' edges"): tracks one sequence of tests/synth_seq
//! (`PP_KIND`, default lowres; `PP_SEED`, the sequence's own seed as the
//! report's `--worst` lines print it) and prints per frame the smoothed and
//! per-frame depth errors (% of the true depth), the lateral error (px) and
//! the rotation errors, each detected face's area, and the signed distance
//! (px, positive outwards) of its corners from the true edge lines, both ends
//! of each edge. With `PP_LINES=1` also what the default detector fits on the
//! frame: each edge's scanline count (0: the fallback line), robust RMS,
//! whether it is a silhouette edge (`S`), and the quad's edge lengths:
//! `PP_SEED=5308871617 PP_LINES=1 cargo run --release -p proxypose-solver --example far_depth_diag`
#[path = "../tests/synth_seq/mod.rs"]
mod synth_seq;

use nalgebra::Vector2;
use proxypose_solver::pose::rotation_angle;
use proxypose_solver::track::TrackerOptions;
use proxypose_solver::{visible_faces, DetectOptions, Detector, Pose};
use synth_seq::{generate, Kind};

fn main() {
    let seed: u64 =
        std::env::var("PP_SEED").map_or(5308871617, |v| v.parse().expect("PP_SEED: a number"));
    let name = std::env::var("PP_KIND").unwrap_or_else(|_| "lowres".into());
    let kind = Kind::HARD
        .iter()
        .copied()
        .find(|k| k.name() == name)
        .expect("PP_KIND: a hard kind");
    let lines = std::env::var_os("PP_LINES").is_some();
    let s = generate(kind, seed);
    let t = synth_seq::track(&s, TrackerOptions::default());
    let mut detector = Detector::new(DetectOptions::default()).unwrap();
    for (f, truth) in t.frames.iter().zip(&s.truth) {
        let z = truth.t.z;
        let dz = |p: &Pose| (p.t.z / z - 1.0) * 100.0;
        let lat = |p: &Pose| {
            let (dx, dy) = (p.t.x / p.t.z - truth.t.x / z, p.t.y / p.t.z - truth.t.y / z);
            (dx * dx + dy * dy).sqrt() * s.intrinsics.fx
        };
        let deg = |p: &Pose| rotation_angle(&p.r, &truth.r).to_degrees();
        let faces: Vec<String> = f
            .faces
            .iter()
            .map(|o| format!("{}:{:.0}", o.face.label(), o.area))
            .collect();
        println!(
            "f{:02} z {z:.3} smoothed dz {:+.2}% lat {:.2} px rot {:.2} | per frame dz {:+.2}% rot {:.2} | {}",
            f.index,
            dz(&f.pose),
            lat(&f.pose),
            deg(&f.pose),
            dz(&f.frame_pose),
            deg(&f.frame_pose),
            faces.join(" ")
        );
        let truth_faces = visible_faces(&s.cube, truth, &s.intrinsics);
        let mut edges = String::new();
        for o in &f.faces {
            let Some((_, c)) = truth_faces.iter().find(|(face, _)| *face == o.face) else {
                continue;
            };
            let g = (c[0] + c[1] + c[2] + c[3]) / 4.0;
            edges += &format!(" {}[", o.face.label());
            for j in 0..4 {
                let (a, b) = (c[j], c[(j + 1) % 4]);
                let d = (b - a).normalize();
                let mut n = Vector2::new(d.y, -d.x);
                if n.dot(&(a - g)) < 0.0 {
                    n = -n;
                }
                let ends = [j, (j + 1) % 4].map(|k| n.dot(&(o.corners[k] - a)));
                edges += &format!(" {:+.2}/{:+.2}", ends[0], ends[1]);
            }
            edges += " ]";
        }
        println!("    edges{edges}");
        if lines {
            for q in detector.detect(&s.frames[f.index].as_frame()) {
                let c = &q.corners;
                let len: Vec<String> = (0..4)
                    .map(|j| format!("{:.1}", (c[(j + 1) % 4] - c[j]).norm()))
                    .collect();
                let fits: Vec<String> = q.lines.map_or(vec!["unrefined".into()], |l| {
                    l.iter()
                        .map(|e| {
                            let sil = if e.silhouette { "S" } else { "" };
                            format!("{}/{:.2}{sil}", e.samples, e.rms)
                        })
                        .collect()
                });
                println!(
                    "    detected {} area {:.0} edges {} lengths {}",
                    q.color.label(),
                    q.area,
                    fits.join(" "),
                    len.join(" ")
                );
            }
        }
    }
}
