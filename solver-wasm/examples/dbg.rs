use proxypose_solver::*;
use std::process::Command;
fn main() {
    let case = std::env::args().nth(1).unwrap();
    let fidx: usize = std::env::args().nth(2).unwrap().parse().unwrap();
    let dir = format!("/work/shared/data/cases/{case}");
    let v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(format!("{dir}/gt.json")).unwrap()).unwrap();
    let fr = &v["frames"][fidx];
    let r: Vec<Vec<f64>> = serde_json::from_value(fr["R"].clone()).unwrap();
    let t: Vec<f64> = serde_json::from_value(fr["t"].clone()).unwrap();
    let pose = Pose::from_rows([[r[0][0], r[0][1], r[0][2]], [r[1][0], r[1][1], r[1][2]], [r[2][0], r[2][1], r[2][2]]], [t[0], t[1], t[2]]);
    let k = Intrinsics::from_focal(512, 512, v["intrinsics"]["fx"].as_f64().unwrap()).unwrap();
    let cube = Cube::new(v["cube_edge"].as_f64().unwrap());
    let out = Command::new("ffmpeg").args(["-v","error","-i",&format!("{dir}/video.mp4"),"-vf",&format!("select=eq(n\\,{fidx})"),"-vframes","1","-f","rawvideo","-pix_fmt","rgb24","-"]).output().unwrap();
    let img = RgbImage { width: 512, height: 512, data: out.stdout };
    let mut det = Detector::new(DetectOptions::default()).unwrap();
    for q in det.detect(&img.as_frame()) {
        let proj: Vec<_> = cube.face_corners(q.color).iter().map(|p| k.project(&pose.apply(p))).collect();
        for c in q.corners {
            let p = proj.iter().min_by(|a, b| (*a - c).norm().total_cmp(&(*b - c).norm())).unwrap();
            println!("{:?} det ({:.2},{:.2}) gt ({:.2},{:.2}) d ({:+.2},{:+.2})", q.color, c.x, c.y, p.x, p.y, c.x - p.x, c.y - p.y);
        }
    }
}
