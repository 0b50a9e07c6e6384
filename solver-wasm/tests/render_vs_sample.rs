//! Our renderer against an exact render made outside the project: frame 0 of the
//! `clean-50` sample case (docs/conventions.md, Rendering). Skips when the
//! shared data folder is absent, as on machines without `shared/`.

use std::fs::File;
use std::io::BufReader;
use std::path::PathBuf;

use proxypose_solver::{AntiAlias, Cube, Intrinsics, Pose, Renderer, RgbImage};

fn case_dir() -> Option<PathBuf> {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    // The workspace sits beside shared/ (…/wt-render/solver-wasm → …/shared).
    let dir = root.join("../../shared/data/cases/clean-50");
    dir.join("frames/000.png").is_file().then_some(dir)
}

fn load_png(path: &PathBuf) -> RgbImage {
    let mut dec = png::Decoder::new(BufReader::new(File::open(path).unwrap()));
    dec.set_transformations(png::Transformations::normalize_to_color8());
    let mut reader = dec.read_info().unwrap();
    let mut buf = vec![0; reader.output_buffer_size().unwrap()];
    let info = reader.next_frame(&mut buf).unwrap();
    let ch = info.color_type.samples();
    assert!(ch >= 3, "expected a colour PNG, got {:?}", info.color_type);
    let mut img = RgbImage::new(info.width, info.height);
    for (d, s) in img.data.chunks_exact_mut(3).zip(buf.chunks_exact(ch)) {
        d.copy_from_slice(&s[..3]);
    }
    img
}

/// Mean absolute and maximum difference per channel.
fn diff(a: &RgbImage, b: &RgbImage) -> ([f64; 3], [u8; 3]) {
    let mut sum = [0u64; 3];
    let mut max = [0u8; 3];
    for (pa, pb) in a.data.chunks_exact(3).zip(b.data.chunks_exact(3)) {
        for c in 0..3 {
            let d = pa[c].abs_diff(pb[c]);
            sum[c] += u64::from(d);
            max[c] = max[c].max(d);
        }
    }
    let n = (a.data.len() / 3) as f64;
    (sum.map(|s| s as f64 / n), max)
}

#[test]
fn render_matches_sample_frame() {
    let Some(dir) = case_dir() else {
        println!("skipping: shared/data/cases/clean-50 not found beside the workspace");
        return;
    };
    let gt: serde_json::Value =
        serde_json::from_reader(BufReader::new(File::open(dir.join("gt.json")).unwrap())).unwrap();
    let ki = &gt["intrinsics"];
    let num = |v: &serde_json::Value| v.as_f64().unwrap();
    let k = Intrinsics {
        fx: num(&ki["fx"]),
        fy: num(&ki["fy"]),
        cx: num(&ki["cx"]),
        cy: num(&ki["cy"]),
        width: ki["width"].as_u64().unwrap() as u32,
        height: ki["height"].as_u64().unwrap() as u32,
    };
    let cube = Cube::new(num(&gt["cube_edge"]));
    let f0 = &gt["frames"][0];
    let r: [[f64; 3]; 3] = std::array::from_fn(|i| std::array::from_fn(|j| num(&f0["R"][i][j])));
    let t: [f64; 3] = std::array::from_fn(|i| num(&f0["t"][i]));
    let pose = Pose::from_rows(r, t);
    let sample = load_png(&dir.join("frames/000.png"));
    assert_eq!((sample.width, sample.height), (k.width, k.height));

    let mut renderer = Renderer::new();
    let mut results = Vec::new();
    // Offsets of the principal point (px, both axes): the design's convention,
    // the half-pixel hypotheses, and the offset that fits the sample best.
    for shift in [0.0, -0.5, 0.5, -0.75] {
        let ks = Intrinsics {
            cx: k.cx + shift,
            cy: k.cy + shift,
            ..k
        };
        for aa in [
            AntiAlias::Exact,
            AntiAlias::Supersample(2),
            AntiAlias::Supersample(4),
        ] {
            let ours = renderer.render(&cube, &pose, &ks, aa);
            let (mad, max) = diff(&ours, &sample);
            let differing = ours
                .data
                .chunks_exact(3)
                .zip(sample.data.chunks_exact(3))
                .filter(|(a, b)| a != b)
                .count();
            println!(
                "cx, cy {shift:+.2} px, {aa:?}: mean |diff| R {:.4} G {:.4} B {:.4}, \
                 max R {} G {} B {}, {differing} pixels differ",
                mad[0], mad[1], mad[2], max[0], max[1], max[2]
            );
            results.push((shift, aa, mad.iter().sum::<f64>() / 3.0));
        }
    }
    let best = results.iter().min_by(|a, b| a.2.total_cmp(&b.2)).unwrap();
    println!("closest: cx, cy {:+.2} px, {:?}", best.0, best.1);
    // A wrong pose convention (mirrored, transposed R, wrong face colours)
    // gives a mean difference of several levels; sub-pixel convention
    // differences stay well below one.
    let as_given = results[0].2;
    assert!(
        as_given < 0.35,
        "mean |diff| {as_given} with the design's conventions"
    );
    assert!(
        best.2 < 0.05,
        "no hypothesis fits the sample: best {best:?}"
    );
}
