//! How the choice of YUV → RGB conversion moves the tracks: every case under
//! `../shared/data/{cases,cases-hard,cases-page}` decoded to its yuv420p planes
//! (the ffmpeg command line), converted by the solver's [`yuv420_to_rgb`] and
//! by alternatives, tracked and scored.
//! `cargo run --release -p proxypose-solver --example decode_compare [-- CASE_PREFIX...]`
#[path = "../tests/common/mod.rs"]
mod common;

use std::path::{Path, PathBuf};
use std::process::Command;

use proxypose_solver::track::TrackerOptions;
use proxypose_solver::{RgbImage, Yuv420Ref, YuvColour};

fn raw(path: &Path, pix: &str, extra: &[&str]) -> Vec<u8> {
    let out = Command::new("ffmpeg")
        .args(["-v", "error"])
        .args(extra)
        .arg("-i")
        .arg(path)
        .args(["-f", "rawvideo", "-pix_fmt", pix, "-"])
        .output()
        .expect("ffmpeg");
    assert!(out.status.success());
    out.stdout
}

fn raw_vf(path: &Path, vf: &str) -> Vec<u8> {
    let out = Command::new("ffmpeg")
        .args(["-v", "error", "-i"])
        .arg(path)
        .args(["-vf", vf, "-f", "rawvideo", "-pix_fmt", "rgb24", "-"])
        .output()
        .expect("ffmpeg");
    assert!(out.status.success());
    out.stdout
}

fn score(case: &common::Case, frames: &[RgbImage]) -> (f64, f64, f64, f64) {
    let (r, m) = common::track_and_score(case, frames, TrackerOptions::default());
    let unflagged = common::unflagged_beyond(&r, &m, 5.0).len();
    if unflagged > 0 {
        eprintln!("  {unflagged} frame(s) beyond 5 deg not flagged suspect");
    }
    (m.are_deg, m.max_rot_err_deg, m.ate_mm, m.rpe_r_deg)
}

fn read_png(p: &Path) -> RgbImage {
    let dec = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(p).unwrap()));
    let mut r = dec.read_info().unwrap();
    let mut buf = vec![0; r.output_buffer_size().unwrap()];
    let info = r.next_frame(&mut buf).unwrap();
    let ch = info.color_type.samples();
    let data: Vec<u8> = buf[..info.buffer_size()]
        .chunks_exact(ch)
        .flat_map(|p| [p[0], p[1], p[2]])
        .collect();
    RgbImage {
        width: info.width,
        height: info.height,
        data,
    }
}

fn main() {
    let filters: Vec<String> = std::env::args().skip(1).collect();
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/data");
    let mut dirs: Vec<PathBuf> = Vec::new();
    for sub in ["cases", "cases-hard", "cases-page"] {
        let Ok(rd) = std::fs::read_dir(root.join(sub)) else {
            continue;
        };
        let mut v: Vec<PathBuf> = rd
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.join("gt.json").is_file())
            .collect();
        v.sort();
        dirs.extend(v);
    }
    // All variants with ALL=1 (float references of other filters and
    // sitings, the ffmpeg CLI's default conversion); else the solver's
    // conversion against swscale's Lanczos, which it reimplements.
    let variants: Vec<&str> = if std::env::var("ALL").is_ok() {
        vec![
            "solver",
            "noise",
            "L-bilinear",
            "C-nearest",
            "C-bilinear",
            "C-bicubic",
            "C-lanczos",
            "ff-rgb24",
            "ff-lanczos",
        ]
    } else {
        vec!["solver", "ff-lanczos"]
    };
    print!("{:14}", "case");
    for v in &variants {
        print!(" {:>20}", v);
    }
    println!("   (ARE deg / max deg)");
    let mut sums = vec![(0.0, 0.0); variants.len()];
    let mut n = 0.0;
    for dir in &dirs {
        let name = dir.file_name().unwrap().to_string_lossy().into_owned();
        if !filters.is_empty() && !filters.iter().any(|f| name.starts_with(f.as_str())) {
            continue;
        }
        let case = common::load_case(dir);
        let (w, h) = (
            case.intrinsics.width as usize,
            case.intrinsics.height as usize,
        );
        let yuv = raw(&case.video, "yuv420p", &[]);
        let (cw, ch) = (w.div_ceil(2), h.div_ceil(2));
        let fsz = w * h + 2 * cw * ch;
        let mut results = Vec::new();
        for v in &variants {
            let frames: Vec<RgbImage> = match *v {
                "ff-rgb24" => common::decode(&case.video, w as u32, h as u32),
                "ff-lanczos" => raw_vf(
                    &case.video,
                    "scale=flags=lanczos+accurate_rnd+full_chroma_int,format=rgb24",
                )
                .chunks_exact(w * h * 3)
                .map(|c| RgbImage {
                    width: w as u32,
                    height: h as u32,
                    data: c.to_vec(),
                })
                .collect(),
                // The solver's conversion plus Gaussian noise of σ = 0.5
                // levels, seeded per case.
                "noise" => yuv
                    .chunks_exact(fsz)
                    .enumerate()
                    .map(|(i, c)| {
                        let rgb = Yuv420Ref::packed(w as u32, h as u32, c, YuvColour::default())
                            .unwrap()
                            .to_rgb();
                        proxypose_solver::synth::add_gaussian_noise(&rgb, 0.5, 1000 + i as u64)
                    })
                    .collect(),
                "solver" => yuv
                    .chunks_exact(fsz)
                    .map(|c| {
                        Yuv420Ref::packed(w as u32, h as u32, c, YuvColour::default())
                            .unwrap()
                            .to_rgb()
                    })
                    .collect(),
                k => yuv
                    .chunks_exact(fsz)
                    .map(|c| {
                        let (yy, rest) = c.split_at(w * h);
                        let (u, vv) = rest.split_at(cw * ch);
                        common::convert_kernel(yy, u, vv, w, h, &k[2..], k.starts_with('C'))
                    })
                    .collect(),
            };
            if name == "clean-50" && dir.join("frames").is_dir() {
                // Error against the exact renders, on pixels near edges.
                let mut err = 0.0;
                let mut cnt = 0.0;
                for (i, f) in frames.iter().enumerate() {
                    let p = dir.join("frames").join(format!("{i:03}.png"));
                    if !p.is_file() {
                        continue;
                    }
                    let gt = read_png(&p);
                    for yy in 1..h - 1 {
                        for xx in 1..w - 1 {
                            let id = |x: usize, y: usize| (y * w + x) * 3;
                            let edge = (0..3).any(|c| {
                                let a = gt.data[id(xx, yy) + c] as i32;
                                [
                                    id(xx + 1, yy),
                                    id(xx - 1, yy),
                                    id(xx, yy + 1),
                                    id(xx, yy - 1),
                                ]
                                .iter()
                                .any(|&j| (gt.data[j + c] as i32 - a).abs() > 20)
                            });
                            if edge {
                                for c in 0..3 {
                                    err += (f.data[id(xx, yy) + c] as f64
                                        - gt.data[id(xx, yy) + c] as f64)
                                        .abs();
                                }
                                cnt += 1.0;
                            }
                        }
                    }
                }
                if cnt > 0.0 {
                    eprintln!(
                        "clean-50 {v}: mean abs error on edge pixels {:.2} (sum of channels)",
                        err / cnt
                    );
                }
            }
            // DUMP=DIR writes every variant's frames as PNG folders
            // DIR/<case>-<variant>/NNN.png, for the CLI to track.
            if let Ok(d) = std::env::var("DUMP") {
                let out = Path::new(&d).join(format!("{name}-{v}"));
                std::fs::create_dir_all(&out).unwrap();
                for (i, f) in frames.iter().enumerate() {
                    let file = std::fs::File::create(out.join(format!("{i:03}.png"))).unwrap();
                    let mut e = png::Encoder::new(std::io::BufWriter::new(file), f.width, f.height);
                    e.set_color(png::ColorType::Rgb);
                    e.write_header().unwrap().write_image_data(&f.data).unwrap();
                }
            }
            results.push(score(&case, &frames));
        }
        if dir.join("frames-page").is_dir() {
            let frames: Vec<RgbImage> = (0..)
                .map(|i| dir.join("frames-page").join(format!("{i:03}.png")))
                .take_while(|p| p.is_file())
                .map(|p| read_png(&p))
                .collect();
            let s = score(&case, &frames);
            eprintln!("{name} page frames: ARE {:.3} max {:.2}", s.0, s.1);
        }
        print!("{name:14}");
        for (i, r) in results.iter().enumerate() {
            print!(" {:>12.3} / {:5.2}", r.0, r.1);
            sums[i].0 += r.0;
            sums[i].1 = f64::max(sums[i].1, r.1);
        }
        println!();
        n += 1.0;
    }
    print!("{:14}", "mean / worst");
    for s in &sums {
        print!(" {:>12.3} / {:5.2}", s.0 / n, s.1);
    }
    println!();
}
