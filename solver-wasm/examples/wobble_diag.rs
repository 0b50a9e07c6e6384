//! Per frame, each detected corner's offset from the ground truth's
//! projection of its cube vertex and from the fitted pose's, for the sample
//! cases whose name starts with the argument (default `wobble`):
//! `PP_CASES=cases-hard cargo run --release -p proxypose-solver --example wobble_diag [-- NAME]`.
//! With `PP_FRAME=n` it also prints frame n's corners and true projections
//! to stderr. It shows whether a video's corners move rigidly: on
//! wobble-62 a vertex seen in two faces is seen at two places.
#[path = "../tests/common/mod.rs"]
mod common;
use proxypose_solver::track::TrackerOptions;
fn main() {
    let name = std::env::args().nth(1).unwrap_or_else(|| "wobble".into());
    let opts = TrackerOptions::default();
    for (case, _, t) in common::pushed_cases(&name, opts) {
        let r = t.finish().unwrap();
        let corr = r.correspondences();
        let est = r.poses();
        let k = r.video_intrinsics();
        for (n, cs) in corr.iter().enumerate() {
            let mut line = format!("f{n:02}");
            for c in cs {
                let g = k.project(&case.poses[n].apply(&c.object));
                let e = k.project(&est[n].apply(&c.object));
                let d = c.image - g;
                let de = c.image - e;
                let v = c.object.map(|x| if x > 0.0 { 1 } else { 0 });
                line += &format!(
                    " [{}{}{} gt {:+.1},{:+.1} fit {:+.1},{:+.1}]",
                    v.x, v.y, v.z, d.x, d.y, de.x, de.y
                );
            }
            println!("{line}");
            if std::env::var("PP_FRAME")
                .ok()
                .and_then(|v| v.parse::<usize>().ok())
                == Some(n)
            {
                for c in cs {
                    let g = k.project(&case.poses[n].apply(&c.object));
                    eprintln!(
                        "P {} {} {} {:.2} {:.2} {:.2} {:.2}",
                        c.object.x, c.object.y, c.object.z, c.image.x, c.image.y, g.x, g.y
                    );
                }
            }
        }
    }
}
