//! Render-then-detect: corners found by the detector against the true projected
//! vertices, on clean renders and after realistic degradations.

use nalgebra::{Vector2, Vector3};
use proxypose_solver::canonical::canonical_pose;
use proxypose_solver::math;
use proxypose_solver::pose::so3_exp;
use proxypose_solver::synth::{add_gaussian_noise, chroma_420_round_trip, gaussian_blur, Rng};
use proxypose_solver::{
    render, AntiAlias, Cube, DetectOptions, Detector, Intrinsics, Pose, RgbImage,
};

/// Random poses like a proxy video's: canonical start for a random query, then
/// a random rotation up to ~70° and a translation within the frame.
fn random_poses(n: usize, seed: u64) -> Vec<Pose> {
    let k = Intrinsics::from_fov_deg(512, 512, 45.0).unwrap();
    let mut rng = Rng::new(seed);
    (0..n)
        .map(|_| {
            let q = Vector2::new(150.0 + 212.0 * rng.uniform(), 150.0 + 212.0 * rng.uniform());
            let p0 = canonical_pose(&k, q);
            let w = Vector3::new(rng.normal(), rng.normal(), rng.normal()) * 0.5;
            let dt = Vector3::new(
                rng.normal() * 0.05,
                rng.normal() * 0.05,
                rng.normal() * 0.15,
            );
            Pose::new(so3_exp(&w) * p0.r, p0.t + dt)
        })
        .collect()
}

/// Distances from each detected corner to the nearest projected vertex of its
/// face, for faces seen well enough to matter (area above 2000 px², about a
/// third of a frontal face). Smaller, foreshortened faces and the corner where
/// a face meets a sliver seen edge-on are less precise; robust PnP and the
/// outlier-face rule handle those (see the per-frame tests).
fn corner_errors(img: &RgbImage, cube: &Cube, pose: &Pose, k: &Intrinsics) -> Vec<f64> {
    let mut det = Detector::new(DetectOptions::default()).unwrap();
    let mut out = Vec::new();
    for q in det.detect(&img.as_frame()) {
        if q.area < 2000.0 {
            continue;
        }
        let proj: Vec<_> = cube
            .face_corners(q.color)
            .iter()
            .map(|v| k.project(&pose.apply(v)))
            .collect();
        for c in q.corners {
            out.push(
                proj.iter()
                    .map(|p| (p - c).norm())
                    .fold(f64::INFINITY, f64::min),
            );
        }
    }
    out
}

fn stats(mut v: Vec<f64>) -> (f64, f64, f64, f64) {
    v.sort_by(|a, b| a.total_cmp(b));
    let n = v.len();
    (
        v.iter().sum::<f64>() / n as f64,
        v[n / 2],
        v[n * 95 / 100],
        v[n - 1],
    )
}

fn run(
    label: &str,
    degrade: impl Fn(RgbImage, u64) -> RgbImage,
    aa: AntiAlias,
) -> (f64, f64, f64, f64) {
    let k = Intrinsics::from_fov_deg(512, 512, 45.0).unwrap();
    let cube = Cube::for_image(512, k.fy);
    let mut errs = Vec::new();
    for (i, p) in random_poses(60, 11).iter().enumerate() {
        let img = degrade(render(&cube, p, &k, aa), i as u64);
        errs.extend(corner_errors(&img, &cube, p, &k));
    }
    let s = stats(errs);
    println!(
        "{label:28} mean {:.3} px, median {:.3}, p95 {:.3}, max {:.3}",
        s.0, s.1, s.2, s.3
    );
    s
}

#[test]
fn clean_renders_give_corners_within_a_quarter_pixel() {
    let (_, median, p95, _) = run("exact coverage", |im, _| im, AntiAlias::Exact);
    assert!(median < 0.01 && p95 < 0.25, "median {median}, p95 {p95}");
    let (_, median, p95, _) = run("2x2 supersampled", |im, _| im, AntiAlias::Supersample(2));
    assert!(median < 0.05 && p95 < 0.25, "median {median}, p95 {p95}");
}

#[test]
fn degraded_renders_give_corners_within_0_8_px() {
    let degrade = |im: RgbImage, seed: u64| {
        chroma_420_round_trip(&add_gaussian_noise(&gaussian_blur(&im, 1.5), 4.0, seed))
    };
    let (_, median, p95, _) = run(
        "blur 1.5 + noise 4 + 4:2:0",
        degrade,
        AntiAlias::Supersample(2),
    );
    assert!(median < 0.15 && p95 < 0.8, "median {median}, p95 {p95}");
}

/// Corner errors (px) of the detected faces whose true area lies in
/// `[lo, hi)` px², on a clean 2×2 supersampled render.
fn small_face_errors(
    cube: &Cube,
    pose: &Pose,
    k: &Intrinsics,
    (lo, hi): (f64, f64),
    out: &mut Vec<f64>,
) {
    let img = render(cube, pose, k, AntiAlias::Supersample(2));
    let proj = proxypose_solver::matching::project_faces(cube, pose, k);
    let mut det = Detector::new(DetectOptions::default()).unwrap();
    for q in det.detect(&img.as_frame()) {
        let Some(truth) = proj[q.color.index()] else {
            continue;
        };
        let area = proxypose_solver::detect::polygon::signed_area(&truth).abs();
        if area < lo || area >= hi {
            continue;
        }
        for c in q.corners {
            out.push(
                truth
                    .iter()
                    .map(|p| (p - c).norm())
                    .fold(f64::INFINITY, f64::min),
            );
        }
    }
}

/// Small faces (600–1500 px², the far end of a receding cube) on clean
/// renders: their short edges must still be fitted along most of their length.
/// A fixed trim at each end of an edge, sized for blurred video, left a few
/// scanlines near the middle, and the extrapolated lines missed the corners by
/// up to 2.5 px (p95 about 0.8 px over this sweep; now about 0.25 px).
#[test]
fn small_faces_on_clean_renders_keep_sub_pixel_corners() {
    let mut errs = Vec::new();
    for (w, h, fov) in [(512, 512, 45.0), (512, 384, 50.0)] {
        let k = Intrinsics::from_fov_deg(w, h, fov).unwrap();
        let cube = Cube::for_image(h, k.fy);
        let mut rng = Rng::new(7);
        for _ in 0..150 {
            let (fw, fh) = (f64::from(w), f64::from(h));
            let q = Vector2::new(
                0.3 * fw + 0.4 * fw * rng.uniform(),
                0.3 * fh + 0.4 * fh * rng.uniform(),
            );
            let p0 = canonical_pose(&k, q);
            let rot = Vector3::new(rng.normal(), rng.normal(), rng.normal()) * 0.6;
            let depth = 1.0 + 1.4 * rng.uniform();
            let pose = Pose::new(so3_exp(&rot) * p0.r, p0.t * depth);
            small_face_errors(&cube, &pose, &k, (600.0, 1500.0), &mut errs);
        }
    }
    assert!(errs.len() > 500, "only {} small-face corners", errs.len());
    let (mean, median, p95, max) = stats(errs);
    println!("small faces: mean {mean:.3} px, median {median:.3}, p95 {p95:.3}, max {max:.3}");
    assert!(median < 0.07 && p95 < 0.4, "median {median}, p95 {p95}");
}

/// The case that showed it: a steady rotation that turns the +x face away
/// until it covers about 600 px² (frame 14: 667 px², corners 1.3–2.5 px off).
#[test]
fn receding_face_of_a_rotating_cube_keeps_its_corners() {
    let k = Intrinsics::from_fov_deg(512, 384, 50.0).unwrap();
    let cube = Cube::for_image(384, k.fy);
    let p0 = canonical_pose(&k, Vector2::new(225.0, 200.0));
    let axis = Vector3::new(0.3, 1.0, 0.2).normalize();
    let mut worst: f64 = 0.0;
    for n in 0..16 {
        let s = f64::from(n);
        let w = axis * (1.5f64.to_radians() * s) + Vector3::new(0.0, 0.0, 0.1 * math::sin(s / 5.0));
        let m = Pose::new(
            so3_exp(&w),
            Vector3::new(
                0.03 * math::sin(s / 5.0),
                0.02 * math::sin(s / 4.0),
                0.08 * math::sin(s / 9.0),
            ),
        );
        let pose = Pose::new(m.r * p0.r, p0.t + m.t);
        let mut errs = Vec::new();
        small_face_errors(&cube, &pose, &k, (0.0, f64::INFINITY), &mut errs);
        assert!(errs.len() >= 12, "frame {n}: {} corners", errs.len());
        worst = errs.iter().copied().fold(worst, f64::max);
    }
    println!("worst corner error {worst:.3} px");
    // 2×2 supersampling quantises coverage to quarters, and a face that
    // narrow fits its edges on a few dozen scanlines: tenths of a pixel remain.
    assert!(worst < 0.8, "worst corner error {worst} px");
}

/// Faces of a far cube (depth 2.2–2.5) with true areas of 560–800 px², under
/// blur σ 0.8, noise 3 and the 4:2:0 chroma round trip: the detector keeps
/// faces above 500 px² (docs/conventions.md, Defaults), and this is that area
/// measured on the face. The coarse polygon through the boundary pixels'
/// centres, eroded further by the blur, fell below 500 for faces near 630 px²
/// (synthetic seed 3 #27 lost three such faces for its last six frames and
/// drifted 0.16 m); the refined quad's area decides now.
#[test]
fn far_faces_above_the_minimum_area_are_kept() {
    let k = Intrinsics::from_fov_deg(512, 512, 45.0).unwrap();
    let cube = Cube::for_image(512, k.fy);
    let mut rng = Rng::new(11);
    let (mut seen, mut kept, mut area_err) = (0usize, 0usize, Vec::new());
    for i in 0..120 {
        let q = Vector2::new(200.0 + 112.0 * rng.uniform(), 200.0 + 112.0 * rng.uniform());
        let p0 = canonical_pose(&k, q);
        let rot = Vector3::new(rng.normal(), rng.normal(), rng.normal()) * 0.6;
        let pose = Pose::new(so3_exp(&rot) * p0.r, p0.t * (2.2 + 0.3 * rng.uniform()));
        let img = render(&cube, &pose, &k, AntiAlias::Supersample(2));
        let img = chroma_420_round_trip(&add_gaussian_noise(&gaussian_blur(&img, 0.8), 3.0, i));
        let quads = Detector::new(DetectOptions::default())
            .unwrap()
            .detect(&img.as_frame());
        for (face, truth) in proxypose_solver::visible_faces(&cube, &pose, &k) {
            let area = proxypose_solver::detect::polygon::signed_area(&truth).abs();
            if !(560.0..800.0).contains(&area) {
                continue;
            }
            seen += 1;
            if let Some(qd) = quads.iter().find(|qd| qd.color == face) {
                kept += 1;
                area_err.push(qd.area / area - 1.0);
            }
        }
    }
    let mean_err = area_err.iter().sum::<f64>() / area_err.len().max(1) as f64;
    println!("far faces 560-800 px²: {kept}/{seen} kept, mean area error {mean_err:+.4}");
    assert!(seen > 40, "only {seen} faces in range");
    assert!(kept as f64 >= 0.95 * seen as f64, "{kept}/{seen} kept");
    assert!(mean_err.abs() < 0.03, "mean area error {mean_err}");
}
