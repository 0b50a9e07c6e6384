#[path = "../tests/common/mod.rs"]
mod common;
use proxypose_solver::matching::identity_colors;
use proxypose_solver::*;
fn main() {
    let name = std::env::args().nth(1).unwrap();
    let case = common::load_case(&std::path::Path::new("/work/shared/data/cases").join(&name));
    let frames = common::decode(&case.video, 512, 512);
    let mut k = case.intrinsics;
    k.cx -= 0.75;
    k.cy -= 0.75;
    let mut solver = FrameSolver::new(k, case.cube, SolveOptions::default()).unwrap();
    for (i, fr) in frames.iter().enumerate() {
        let r = solver
            .solve(
                &fr.as_frame(),
                Some(&case.poses[i.saturating_sub(1)]),
                &identity_colors(),
            )
            .unwrap();
        let mut line = format!("f{i:02}");
        for vtx in [0usize, 1, 2, 3, 4, 5, 6, 7] {
            let mut sum = nalgebra::Vector2::zeros();
            let mut n = 0;
            for f in &r.faces {
                for (j, v) in f.face.vertices().iter().enumerate() {
                    if *v == vtx {
                        sum += f.corners[j];
                        n += 1;
                    }
                }
            }
            if n > 0 {
                let gt = k.project(&case.poses[i].apply(&case.cube.vertex(vtx)));
                let d = sum / n as f64 - gt;
                line += &format!(" v{vtx}({:+.1},{:+.1})", d.x, d.y);
            }
        }
        println!("{line}");
    }
}
