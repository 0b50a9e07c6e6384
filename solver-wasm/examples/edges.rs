// Signed offsets of detected edges vs GT edges on clean-50, split by edge type.
#[path = "../tests/common/mod.rs"]
mod common;
use proxypose_solver::matching::identity_colors;
use proxypose_solver::*;
fn main() {
    let src = std::env::args().nth(1).unwrap_or("png".into());
    let case = common::load_case(std::path::Path::new("/work/shared/data/cases/clean-50"));
    let frames = if src == "png" {
        common::decode(
            std::path::Path::new("/work/shared/data/cases/clean-50/frames/%03d.png"),
            512,
            512,
        )
    } else {
        common::decode(&case.video, 512, 512)
    };
    let off: f64 = std::env::args()
        .nth(2)
        .map(|v| v.parse().unwrap())
        .unwrap_or(0.75);
    let mut k = case.intrinsics;
    k.cx -= off;
    k.cy -= off;
    let mut solver = FrameSolver::new(k, case.cube, SolveOptions::default()).unwrap();
    let (mut int, mut sil) = (Vec::new(), Vec::new());
    for (i, fr) in frames.iter().enumerate() {
        let r = solver
            .solve(
                &fr.as_frame(),
                Some(&case.poses[i.saturating_sub(1)]),
                &identity_colors(),
            )
            .unwrap();
        let visible: Vec<Face> = r.faces.iter().map(|f| f.face).collect();
        for f in &r.faces {
            let v = f.face.vertices();
            let g: Vec<_> = (0..4)
                .map(|j| (f.corners[j] + f.corners[(j + 1) % 4]) / 2.0)
                .collect();
            let c = f
                .corners
                .iter()
                .fold(nalgebra::Vector2::zeros(), |a, b| a + b)
                / 4.0;
            for j in 0..4 {
                let (a, b) = (f.corners[j], f.corners[(j + 1) % 4]);
                let d = (b - a).normalize();
                let mut n = nalgebra::Vector2::new(d.y, -d.x);
                if n.dot(&(a - c)) < 0.0 {
                    n = -n;
                }
                let (va, vb) = (v[j], v[(j + 1) % 4]);
                let ga = k.project(&case.poses[i].apply(&case.cube.vertex(va)));
                let gb = k.project(&case.poses[i].apply(&case.cube.vertex(vb)));
                let gm = (ga + gb) / 2.0;
                let s = n.dot(&(g[j] - gm)); // + means detected edge lies outside GT
                let shared = visible.iter().any(|o| {
                    *o != f.face && o.vertices().contains(&va) && o.vertices().contains(&vb)
                });
                if shared {
                    int.push(s)
                } else {
                    sil.push(s)
                }
            }
        }
    }
    let st = |v: &Vec<f64>| {
        let m = v.iter().sum::<f64>() / v.len() as f64;
        let sd = (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / v.len() as f64).sqrt();
        (v.len(), m, sd)
    };
    println!(
        "{src} offset {off}: internal {:?}  silhouette {:?}  (n, mean outward offset px, sd)",
        st(&int),
        st(&sil)
    );
}
