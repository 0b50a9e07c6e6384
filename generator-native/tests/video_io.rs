//! Video and file I/O: round trips, the sample proxy videos against the `ffmpeg`
//! CLI, error cases, and bounded memory on a long video.
//!
//! Tests that need `/work/shared/data/cases` or the `ffmpeg` CLI print why they
//! skip and pass when either is missing.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::Mutex;

use proxypose::video::{
    decoder_threading, open_video, open_video_with_threads, FrameSource, OutputKind, Quality,
    VideoError, VideoWriter, WriterOptions,
};
use proxypose::RgbImage;

/// Serialises the tests that hold many frames, so that the memory test's RSS
/// reading is not disturbed by them.
static HEAVY: Mutex<()> = Mutex::new(());

fn heavy() -> std::sync::MutexGuard<'static, ()> {
    HEAVY.lock().unwrap_or_else(|e| e.into_inner())
}

fn cases_dir() -> Option<PathBuf> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/data/cases");
    if dir.is_dir() {
        Some(dir)
    } else {
        eprintln!("skipped: {} does not exist", dir.display());
        None
    }
}

fn sample_videos() -> Vec<PathBuf> {
    let Some(dir) = cases_dir() else {
        return Vec::new();
    };
    let mut v: Vec<PathBuf> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path().join("video.mp4"))
        .filter(|p| p.is_file())
        .collect();
    v.sort();
    v
}

fn have_ffmpeg_cli() -> bool {
    let ok = Command::new("ffmpeg")
        .arg("-version")
        .output()
        .is_ok_and(|o| o.status.success());
    if !ok {
        eprintln!("skipped: no ffmpeg CLI on PATH");
    }
    ok
}

/// All frames of `path` as packed RGB24, decoded by the `ffmpeg` CLI.
fn cli_rgb(path: &Path, extra: &[&str]) -> Vec<u8> {
    let out = Command::new("ffmpeg")
        .args(["-v", "error", "-i"])
        .arg(path)
        .args(extra)
        .args(["-f", "rawvideo", "-pix_fmt", "rgb24", "-"])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    out.stdout
}

/// All frames of `path` as the `ffmpeg` CLI's raw yuv420p planes (not
/// rotated), converted by the solver's own YUV conversion and then turned
/// `rotation` degrees clockwise: what the in-process decoder must give
/// byte for byte, and what the page gives from WebCodecs' planes.
fn cli_planes_through_solver(path: &Path, w: u32, h: u32, rotation: u32) -> Vec<u8> {
    let out = Command::new("ffmpeg")
        .args(["-v", "error", "-noautorotate", "-i"])
        .arg(path)
        .args(["-f", "rawvideo", "-pix_fmt", "yuv420p", "-"])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let n = (w * h) as usize + 2 * (w.div_ceil(2) * h.div_ceil(2)) as usize;
    out.stdout
        .chunks_exact(n)
        .flat_map(|c| {
            let rgb = proxypose_solver::Yuv420Ref::packed(w, h, c, Default::default())
                .unwrap()
                .to_rgb();
            proxypose_solver::image::rotate_clockwise(rgb, rotation).data
        })
        .collect()
}

fn read_all(path: &Path) -> (Box<dyn FrameSource>, Vec<RgbImage>) {
    let mut src = open_video(path).unwrap_or_else(|e| panic!("{e}"));
    let mut frames = Vec::new();
    while let Some(f) = src.next_frame().unwrap_or_else(|e| panic!("{e}")) {
        frames.push(f);
    }
    (src, frames)
}

fn concat(frames: &[RgbImage]) -> Vec<u8> {
    frames.iter().flat_map(|f| f.data.iter().copied()).collect()
}

fn mean_abs(a: &[u8], b: &[u8]) -> f64 {
    assert_eq!(a.len(), b.len());
    let sum: u64 = a
        .iter()
        .zip(b)
        .map(|(x, y)| u64::from(x.abs_diff(*y)))
        .sum();
    sum as f64 / a.len() as f64
}

const FACE_COLOURS: [[u8; 3]; 6] = [
    [255, 255, 255],
    [255, 255, 0],
    [0, 230, 230],
    [75, 240, 0],
    [30, 30, 255],
    [255, 10, 10],
];

/// Frame `i`: black with three flat rectangles of cube-face colours that move.
fn synthetic(w: u32, h: u32, i: u32) -> RgbImage {
    let mut img = RgbImage::new(w, h);
    let rects = [
        (w / 8 + i % (w / 4), h / 8, w / 3, h / 3),
        (w / 2, h / 2 - (i % (h / 4)), w / 3, h / 4),
        (w / 10, h * 2 / 3, w / 4, h / 4),
    ];
    for (k, (x0, y0, rw, rh)) in rects.into_iter().enumerate() {
        let c = FACE_COLOURS[(k + i as usize) % 6];
        for y in y0..(y0 + rh).min(h) {
            for x in x0..(x0 + rw).min(w) {
                let p = ((y * w + x) * 3) as usize;
                img.data[p..p + 3].copy_from_slice(&c);
            }
        }
    }
    img
}

/// Pixels whose (2r+1)² neighbourhood in `img` is one flat colour.
fn flat_interior(img: &RgbImage, r: i64) -> Vec<usize> {
    let (w, h) = (img.width as i64, img.height as i64);
    let px = |x: i64, y: i64| {
        let p = ((y * w + x) * 3) as usize;
        &img.data[p..p + 3]
    };
    let mut out = Vec::new();
    for y in r..h - r {
        for x in r..w - r {
            let c = px(x, y);
            if (-r..=r).all(|dy| (-r..=r).all(|dx| px(x + dx, y + dy) == c)) {
                out.push(((y * w + x) * 3) as usize);
            }
        }
    }
    out
}

fn write_video(path: &Path, frames: &[RgbImage], options: WriterOptions) {
    let mut w = VideoWriter::create(path, options).unwrap_or_else(|e| panic!("{e}"));
    for f in frames {
        w.write_frame(f).unwrap_or_else(|e| panic!("{e}"));
    }
    assert_eq!(w.finish().unwrap_or_else(|e| panic!("{e}")), path);
}

fn dir_names(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    v.sort();
    v
}

/// The error must name the file and fit on one line.
fn assert_names(err: &VideoError, file: &Path) {
    let msg = err.to_string();
    let name = file.file_name().unwrap().to_string_lossy();
    assert!(msg.contains(&*name), "'{msg}' does not name {name}");
    assert!(!msg.contains('\n'), "'{msg}' is not one line");
    eprintln!("ok, error reads: {msg}");
}

fn open_err(path: &Path) -> VideoError {
    match open_video(path) {
        Ok(_) => panic!("{} opened", path.display()),
        Err(e) => e,
    }
}

#[test]
fn mp4_round_trip_keeps_count_size_and_colours() {
    let tmp = tempfile::tempdir().unwrap();
    let path = tmp.path().join("synthetic.mp4");
    // 126 * 3 bytes is not a multiple of FFmpeg's row alignment, so this also
    // exercises the row-by-row copy out of padded frames.
    let frames: Vec<RgbImage> = (0..30).map(|i| synthetic(126, 96, i)).collect();
    write_video(&path, &frames, WriterOptions::default());
    assert_eq!(
        dir_names(tmp.path()),
        ["synthetic.mp4"],
        "temporary files left behind"
    );

    let (src, back) = read_all(&path);
    let info = src.info();
    assert_eq!((info.width, info.height), (126, 96));
    assert_eq!(info.fps, Some(24.0));
    assert_eq!(info.frame_count, Some(30));
    assert_eq!(back.len(), 30);
    assert_eq!(src.frames_read(), 30);
    // Well inside the flat rectangles (and the black around them) colours must
    // survive; near edges H.264's chroma transform rings by up to ~30 levels at
    // CRF 18, so those pixels only count towards the mean.
    let (mut worst, mut interior_sum, mut interior_n) = (0u8, 0u64, 0u64);
    for (a, b) in frames.iter().zip(&back) {
        assert_eq!((b.width, b.height, b.data.len()), (126, 96, 126 * 96 * 3));
        for p in flat_interior(a, 8) {
            for c in 0..3 {
                let d = a.data[p + c].abs_diff(b.data[p + c]);
                worst = worst.max(d);
                interior_sum += u64::from(d);
                interior_n += 1;
            }
        }
    }
    let interior = interior_sum as f64 / interior_n as f64;
    let mad = mean_abs(&concat(&frames), &concat(&back));
    eprintln!(
        "mp4 round trip: mean abs {mad:.3}; 8 px inside flat areas: mean {interior:.3}, worst {worst}"
    );
    assert!(mad < 3.0, "mean abs {mad}");
    assert!(interior < 1.5, "flat interior mean abs {interior}");
    assert!(worst <= 16, "flat interior off by {worst}");
}

#[test]
fn webm_round_trip_with_odd_size() {
    let tmp = tempfile::tempdir().unwrap();
    let path = tmp.path().join("odd.webm");
    let frames: Vec<RgbImage> = (0..10).map(|i| synthetic(127, 95, i)).collect();
    let mut w = match VideoWriter::create(&path, WriterOptions::default()) {
        Ok(w) => w,
        Err(e) => {
            eprintln!("skipped: {e}");
            return;
        }
    };
    for f in &frames {
        w.write_frame(f).unwrap();
    }
    w.finish().unwrap();
    let (src, back) = read_all(&path);
    assert_eq!((src.info().width, src.info().height), (127, 95));
    assert_eq!(back.len(), 10);
    let mad = mean_abs(&concat(&frames), &concat(&back));
    eprintln!("webm round trip (127x95): mean abs {mad:.3}");
    assert!(mad < 4.0, "mean abs {mad}");
}

#[test]
fn png_folder_round_trip_is_exact() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("frames");
    // Noise, so any lossy step would show.
    let mut seed = 12345u32;
    let frames: Vec<RgbImage> = (0..12)
        .map(|_| {
            let data = (0..33 * 17 * 3)
                .map(|_| {
                    seed = seed.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
                    (seed >> 24) as u8
                })
                .collect();
            RgbImage {
                width: 33,
                height: 17,
                data,
            }
        })
        .collect();
    let mut w = VideoWriter::create(&out, WriterOptions::default()).unwrap();
    assert_eq!(w.kind(), OutputKind::PngFolder);
    for f in &frames {
        w.write_frame(f).unwrap();
    }
    w.finish().unwrap();
    assert_eq!(dir_names(tmp.path()), ["frames"]);
    let names = dir_names(&out);
    assert_eq!(names.len(), 12);
    assert_eq!(names[0], "000000.png");
    assert_eq!(names[11], "000011.png");

    let (src, back) = read_all(&out);
    assert_eq!(src.info().frame_count, Some(12));
    assert_eq!(back, frames);

    // Writing again replaces the earlier output as a whole.
    let mut w = VideoWriter::create(&out, WriterOptions::default()).unwrap();
    for f in &frames[..3] {
        w.write_frame(f).unwrap();
    }
    w.finish().unwrap();
    assert_eq!(dir_names(&out).len(), 3);
    assert_eq!(dir_names(tmp.path()), ["frames"]);
}

#[test]
fn folder_frames_sort_naturally_and_skip_other_files() {
    let tmp = tempfile::tempdir().unwrap();
    for i in [10u8, 2, 1] {
        let img = RgbImage {
            width: 4,
            height: 2,
            data: vec![i; 24],
        };
        image::save_buffer(
            tmp.path().join(format!("f{i}.png")),
            &img.data,
            4,
            2,
            image::ExtendedColorType::Rgb8,
        )
        .unwrap();
    }
    // A JPEG counts too; notes and hidden files do not.
    image::save_buffer(
        tmp.path().join("f11.jpg"),
        &[200u8; 24],
        4,
        2,
        image::ExtendedColorType::Rgb8,
    )
    .unwrap();
    std::fs::write(tmp.path().join("notes.txt"), "x").unwrap();
    std::fs::write(tmp.path().join(".f0.png"), "junk").unwrap();
    let (_, frames) = read_all(tmp.path());
    let firsts: Vec<u8> = frames.iter().map(|f| f.data[0]).collect();
    assert_eq!(&firsts[..3], [1, 2, 10]);
    assert!(firsts[3].abs_diff(200) <= 3, "{firsts:?}");
}

#[test]
fn odd_size_mp4_is_refused_or_padded() {
    let tmp = tempfile::tempdir().unwrap();
    let path = tmp.path().join("odd.mp4");
    let frame = synthetic(127, 95, 0);
    let mut w = VideoWriter::create(&path, WriterOptions::default()).unwrap();
    let err = w.write_frame(&frame).unwrap_err();
    assert!(matches!(err, VideoError::BadFrame { .. }), "{err}");
    assert_names(&err, &path);
    assert!(err.to_string().contains("127x95"));
    drop(w);
    assert!(
        dir_names(tmp.path()).is_empty(),
        "left {:?}",
        dir_names(tmp.path())
    );

    let options = WriterOptions {
        pad_odd: true,
        deterministic: false,
        ..Default::default()
    };
    write_video(&path, &[frame.clone(), frame], options);
    let (src, back) = read_all(&path);
    assert_eq!((src.info().width, src.info().height), (128, 96));
    assert_eq!(back.len(), 2);
}

#[test]
fn writer_never_leaves_partial_output() {
    let tmp = tempfile::tempdir().unwrap();
    let path = tmp.path().join("out.mp4");
    std::fs::write(&path, b"previous result").unwrap();

    // Dropped without finish: the old file stays, no temporary remains.
    let mut w = VideoWriter::create(&path, WriterOptions::default()).unwrap();
    for i in 0..5 {
        w.write_frame(&synthetic(64, 48, i)).unwrap();
    }
    drop(w);
    assert_eq!(std::fs::read(&path).unwrap(), b"previous result");
    assert_eq!(dir_names(tmp.path()), ["out.mp4"]);

    // A frame of the wrong size is refused; the frames before it still finish.
    let mut w = VideoWriter::create(&path, WriterOptions::default()).unwrap();
    w.write_frame(&synthetic(64, 48, 0)).unwrap();
    let err = w.write_frame(&synthetic(32, 48, 1)).unwrap_err();
    assert_names(&err, &path);
    w.write_frame(&synthetic(64, 48, 2)).unwrap();
    w.finish().unwrap();
    assert_eq!(dir_names(tmp.path()), ["out.mp4"]);
    let (_, back) = read_all(&path);
    assert_eq!(back.len(), 2);

    // Nothing written: an error, and no output.
    let empty = tmp.path().join("empty.mp4");
    let err = VideoWriter::create(&empty, WriterOptions::default())
        .unwrap()
        .finish()
        .unwrap_err();
    assert_names(&err, &empty);
    let folder = tmp.path().join("frames");
    VideoWriter::create(&folder, WriterOptions::default())
        .unwrap()
        .write_frame(&synthetic(8, 8, 0))
        .unwrap();
    assert_eq!(dir_names(tmp.path()), ["out.mp4"]);

    // A malformed frame buffer is an error, not a panic.
    let mut w = VideoWriter::create(&folder, WriterOptions::default()).unwrap();
    let bad = RgbImage {
        width: 8,
        height: 8,
        data: vec![0; 10],
    };
    assert_names(&w.write_frame(&bad).unwrap_err(), &folder);
    drop(w);

    // Bad settings and unknown outputs are refused up front.
    let opts = WriterOptions {
        quality: Quality::Crf(80),
        ..Default::default()
    };
    assert_names(&VideoWriter::create(&path, opts).err().unwrap(), &path);
    let opts = WriterOptions {
        fps: 0.0,
        ..Default::default()
    };
    assert_names(&VideoWriter::create(&path, opts).err().unwrap(), &path);
    let avi = tmp.path().join("x.avi");
    assert_names(
        &VideoWriter::create(&avi, WriterOptions::default())
            .err()
            .unwrap(),
        &avi,
    );
    assert_eq!(dir_names(tmp.path()), ["out.mp4"]);
}

#[test]
fn bitrate_quality_and_other_frame_rates() {
    let tmp = tempfile::tempdir().unwrap();
    let path = tmp.path().join("b.mp4");
    let frames: Vec<RgbImage> = (0..8).map(|i| synthetic(64, 64, i)).collect();
    let opts = WriterOptions {
        fps: 30000.0 / 1001.0,
        quality: Quality::Bitrate(2_000_000),
        pad_odd: false,
        deterministic: false,
    };
    write_video(&path, &frames, opts);
    let (src, back) = read_all(&path);
    assert_eq!(back.len(), 8);
    let fps = src.info().fps.unwrap();
    assert!((fps - 29.97).abs() < 0.01, "{fps}");
}

#[test]
fn sample_videos_decode_like_the_ffmpeg_cli() {
    let videos = sample_videos();
    if videos.is_empty() {
        eprintln!("skipped: no sample videos");
        return;
    }
    let cli = have_ffmpeg_cli();
    let _guard = heavy();
    for video in &videos {
        let case = video
            .parent()
            .unwrap()
            .file_name()
            .unwrap()
            .to_string_lossy();
        let t0 = std::time::Instant::now();
        let (src, frames) = read_all(video);
        let ms = t0.elapsed().as_secs_f64() * 1000.0 / frames.len() as f64;
        assert_eq!(frames.len(), 49, "{case}");
        assert_eq!((src.info().width, src.info().height), (512, 512));
        assert_eq!(src.info().frame_count, Some(49));
        assert_eq!(src.info().fps, Some(24.0));
        assert!(frames.iter().all(|f| f.data.len() == 512 * 512 * 3));
        let ours = concat(&frames);
        let mut line = format!("{case}: {ms:.2} ms/frame (open + decode + convert)");
        if cli {
            // The pixels the page gets from the same planes, exactly.
            assert!(
                ours == cli_planes_through_solver(video, 512, 512, 0),
                "{case}: in-process decoding differs from the solver's conversion of FFmpeg's planes"
            );
            let default = mean_abs(&ours, &cli_rgb(video, &[]));
            let same = mean_abs(
                &ours,
                &cli_rgb(
                    video,
                    &["-sws_flags", "lanczos+accurate_rnd+full_chroma_int"],
                ),
            );
            line += &format!(
                "; mean abs vs `ffmpeg -pix_fmt rgb24`: {default:.4} (CLI defaults), {same:.4} (CLI with our swscale flags)"
            );
            // The CLI's default conversion takes the nearest chroma sample; ours
            // interpolates, so they differ a little, only near colour edges.
            // Ours reimplements swscale's Lanczos in integers: within rounding.
            assert!(default < 1.0, "{case}: {default}");
            assert!(same < 0.05, "{case}: {same}");
        }
        let gt_dir = video.parent().unwrap().join("frames");
        if gt_dir.is_dir() {
            let (_, gt) = read_all(&gt_dir);
            assert_eq!(gt.len(), 49);
            let vs_gt = mean_abs(&ours, &concat(&gt));
            line += &format!("; mean abs vs exact PNG renders {vs_gt:.4}");
            if cli {
                line += &format!(
                    " (CLI defaults: {:.4})",
                    mean_abs(&cli_rgb(video, &[]), &concat(&gt))
                );
            }
        }
        eprintln!("{line}");
    }
}

#[test]
fn rotated_gif_and_audio_inputs_match_the_cli() {
    if !have_ffmpeg_cli() {
        return;
    }
    let tmp = tempfile::tempdir().unwrap();
    let plain = tmp.path().join("plain.mp4");
    let frames: Vec<RgbImage> = (0..6).map(|i| synthetic(96, 64, i)).collect();
    write_video(&plain, &frames, WriterOptions::default());

    let rotated = tmp.path().join("rotated.mp4");
    let status = Command::new("ffmpeg")
        .args(["-v", "error", "-i"])
        .arg(&plain)
        .args(["-c", "copy", "-metadata:s:v:0", "rotate=90"])
        .arg(&rotated)
        .status()
        .unwrap();
    assert!(status.success());
    let (src, back) = read_all(&rotated);
    // The tag's direction is FFmpeg's business; what matters is that we turn the
    // frames the way the CLI (and players) do.
    assert!(
        matches!(src.info().rotation, 90 | 270),
        "{}",
        src.info().rotation
    );
    assert_eq!((src.info().width, src.info().height), (64, 96));
    let rotation = src.info().rotation;
    assert!(
        concat(&back) == cli_planes_through_solver(&rotated, 96, 64, rotation),
        "rotated: not the solver's conversion of FFmpeg's planes, turned upright"
    );
    let d = mean_abs(
        &concat(&back),
        &cli_rgb(
            &rotated,
            &["-sws_flags", "lanczos+accurate_rnd+full_chroma_int"],
        ),
    );
    assert!(d < 0.05, "rotated: mean abs vs CLI {d}");

    let gif = tmp.path().join("anim.gif");
    let status = Command::new("ffmpeg")
        .args(["-v", "error", "-i"])
        .arg(&plain)
        .arg(&gif)
        .status()
        .unwrap();
    assert!(status.success());
    let (src, back) = read_all(&gif);
    assert_eq!(back.len(), 6);
    assert_eq!((src.info().width, src.info().height), (96, 64));
    let d = mean_abs(&concat(&back), &cli_rgb(&gif, &[]));
    assert!(d < 0.5, "gif: mean abs vs CLI {d}");

    // Audio packets in between are skipped.
    let with_audio = tmp.path().join("with-audio.mkv");
    let status = Command::new("ffmpeg")
        .args(["-v", "error", "-i"])
        .arg(&plain)
        .args(["-f", "lavfi", "-i", "sine=d=1", "-shortest", "-c:v", "copy"])
        .arg(&with_audio)
        .status()
        .unwrap();
    assert!(status.success());
    let (_, back) = read_all(&with_audio);
    assert_eq!(back.len(), 6);
}

#[test]
fn bad_inputs_are_errors_naming_the_file() {
    let tmp = tempfile::tempdir().unwrap();
    let t = tmp.path();

    let missing = t.join("missing.mp4");
    let err = open_err(&missing);
    assert!(matches!(err, VideoError::NotFound { .. }), "{err}");
    assert_names(&err, &missing);

    let text = t.join("notes.mp4");
    std::fs::write(&text, "this is not a video\n".repeat(200)).unwrap();
    assert_names(&open_err(&text), &text);

    let zero = t.join("zero-bytes.mp4");
    std::fs::write(&zero, b"").unwrap();
    assert_names(&open_err(&zero), &zero);

    // Ours has its index up front (faststart); the samples have it at the end.
    let ours = t.join("ours.mp4");
    let frames: Vec<RgbImage> = (0..24).map(|i| synthetic(128, 128, i)).collect();
    write_video(&ours, &frames, WriterOptions::default());
    let mut reals = vec![ours];
    reals.extend(sample_videos().into_iter().take(1));
    for real in &reals {
        let bytes = std::fs::read(real).unwrap();
        // First 2 KB of a real MP4.
        let truncated = t.join("truncated.mp4");
        std::fs::write(&truncated, &bytes[..2048]).unwrap();
        assert_names(&open_err(&truncated), &truncated);

        // Cut in the middle: the demuxer may deliver what is there or stop with
        // an error, but must not panic; an error must name the file.
        let half = t.join("half.mp4");
        std::fs::write(&half, &bytes[..bytes.len() / 2]).unwrap();
        match open_video(&half) {
            Err(e) => assert_names(&e, &half),
            Ok(mut src) => loop {
                match src.next_frame() {
                    Ok(Some(_)) => {}
                    Ok(None) => {
                        eprintln!("half of {}: {} frames", real.display(), src.frames_read());
                        break;
                    }
                    Err(e) => {
                        assert_names(&e, &half);
                        break;
                    }
                }
            },
        }
    }

    // MP4 muxers drop empty tracks, so a zero-frame video is a Y4M header alone.
    let zero_frames = t.join("zero-frames.y4m");
    std::fs::write(&zero_frames, "YUV4MPEG2 W64 H48 F24:1 Ip A1:1 C420jpeg\n").unwrap();
    let err = open_err(&zero_frames);
    assert!(matches!(err, VideoError::NoFrames { .. }), "{err}");
    assert_names(&err, &zero_frames);

    let audio = t.join("tone.wav");
    write_wav(&audio);
    let err = open_err(&audio);
    assert!(matches!(err, VideoError::NoVideoStream { .. }), "{err}");
    assert_names(&err, &audio);

    let empty = t.join("empty-folder");
    std::fs::create_dir(&empty).unwrap();
    std::fs::write(empty.join("readme.txt"), "no frames here").unwrap();
    let err = open_err(&empty);
    assert!(matches!(err, VideoError::EmptyFolder { .. }), "{err}");
    assert_names(&err, &empty);

    let mixed = t.join("mixed");
    std::fs::create_dir(&mixed).unwrap();
    for (name, w) in [("0001.png", 8u32), ("0002.png", 8), ("0003.png", 9)] {
        let data = vec![100u8; (w * 6 * 3) as usize];
        image::save_buffer(
            mixed.join(name),
            &data,
            w,
            6,
            image::ExtendedColorType::Rgb8,
        )
        .unwrap();
    }
    let err = open_err(&mixed);
    assert!(matches!(err, VideoError::FrameSizeMismatch { .. }), "{err}");
    assert_names(&err, &mixed.join("0003.png"));

    let corrupt = t.join("corrupt");
    std::fs::create_dir(&corrupt).unwrap();
    std::fs::write(corrupt.join("0001.png"), b"\x89PNG\r\n\x1a\n garbage").unwrap();
    assert_names(&open_err(&corrupt), &corrupt.join("0001.png"));
}

/// A short mono 8 kHz 16-bit WAV: a valid media file with no video.
fn write_wav(path: &Path) {
    let samples: Vec<u8> = (0..8000i32)
        .flat_map(|i| ((((i as f32) * 0.05).sin() * 8000.0) as i16).to_le_bytes())
        .collect();
    let mut b = Vec::new();
    b.extend_from_slice(b"RIFF");
    b.extend_from_slice(&(36 + samples.len() as u32).to_le_bytes());
    b.extend_from_slice(b"WAVEfmt ");
    b.extend_from_slice(&16u32.to_le_bytes());
    b.extend_from_slice(&1u16.to_le_bytes()); // PCM
    b.extend_from_slice(&1u16.to_le_bytes()); // mono
    b.extend_from_slice(&8000u32.to_le_bytes());
    b.extend_from_slice(&16000u32.to_le_bytes());
    b.extend_from_slice(&2u16.to_le_bytes());
    b.extend_from_slice(&16u16.to_le_bytes());
    b.extend_from_slice(b"data");
    b.extend_from_slice(&(samples.len() as u32).to_le_bytes());
    b.extend_from_slice(&samples);
    std::fs::write(path, b).unwrap();
}

fn rss_kib() -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmRSS:"))?;
    line.split_whitespace().nth(1)?.parse().ok()
}

#[test]
fn long_video_decodes_in_bounded_memory() {
    const N: u32 = 2000;
    let _guard = heavy();
    let tmp = tempfile::tempdir().unwrap();
    let path = tmp.path().join("long.mp4");
    let mut w = VideoWriter::create(
        &path,
        WriterOptions {
            quality: Quality::Crf(28),
            ..Default::default()
        },
    )
    .unwrap();
    for i in 0..N {
        w.write_frame(&synthetic(128, 128, i)).unwrap();
    }
    w.finish().unwrap();

    let mut src = open_video(&path).unwrap();
    assert_eq!(src.info().frame_count, Some(u64::from(N)));
    let mut n = 0u32;
    let mut rss_early = None;
    let mut checksum = 0u64;
    while let Some(f) = src.next_frame().unwrap() {
        // Each frame is dropped here; the source must not keep its own copies.
        checksum = checksum.wrapping_add(u64::from(f.data[(64 * 128 + 64) * 3]));
        n += 1;
        if n == 100 {
            rss_early = rss_kib();
        }
    }
    assert_eq!(n, N);
    assert!(
        src.next_frame().unwrap().is_none(),
        "source restarted after the end"
    );
    // 2,000 frames of 128x128 are 98 MB; keeping them would show.
    if let (Some(early), Some(late)) = (rss_early, rss_kib()) {
        let grown = late.saturating_sub(early);
        eprintln!("RSS after frame 100: {early} KiB; after frame {N}: {late} KiB (+{grown} KiB); checksum {checksum}");
        assert!(grown < 48 * 1024, "RSS grew by {grown} KiB while decoding");
    }
}

/// Leaves the heap full of freed blocks of every small size holding `fill`.
fn pollute_heap(fill: u8) {
    let mut blocks = Vec::new();
    for i in 0..4000usize {
        let len = 16 + (i * 7919) % (96 * 1024);
        blocks.push(vec![fill.wrapping_add(i as u8); len]);
    }
    // Freed in a scrambled order, so that the bins hold a mix.
    for i in (0..blocks.len()).rev().step_by(2) {
        blocks.swap_remove(i);
    }
    drop(blocks);
}

#[test]
fn deterministic_encodes_do_not_depend_on_old_heap_contents() {
    let _g = heavy();
    let tmp = tempfile::tempdir().unwrap();
    // Textured frames, so that the encoder has decisions to make.
    let frames: Vec<RgbImage> = (0..30)
        .map(|i| {
            let mut f = synthetic(96, 64, i);
            for (k, v) in f.data.iter_mut().enumerate() {
                *v = v.wrapping_add(((k as u32 * 2_654_435_761 + i * 97) >> 27) as u8);
            }
            f
        })
        .collect();
    let options = WriterOptions {
        deterministic: true,
        ..Default::default()
    };
    let mut outs = Vec::new();
    for (n, fill) in [0x13u8, 0xC7, 0x5A].into_iter().enumerate() {
        pollute_heap(fill);
        let path = tmp.path().join(format!("{n}.mp4"));
        write_video(&path, &frames, options);
        outs.push(std::fs::read(&path).unwrap());
    }
    assert!(
        outs.iter().all(|o| *o == outs[0]),
        "the same frames encoded to different bytes: sizes {:?}",
        outs.iter().map(Vec::len).collect::<Vec<_>>()
    );
}

/// Every Y, U and V byte a decoder gives for `path`, with `threads` threads
/// as [`decoder_threading`] sets them.
fn decoded_planes(path: &Path, threads: usize) -> (usize, Vec<u8>) {
    use ffmpeg_next::{codec, format, frame, media};
    let mut input = format::input(&path).unwrap();
    let stream = input.streams().best(media::Type::Video).unwrap();
    let index = stream.index();
    let mut ctx = codec::context::Context::from_parameters(stream.parameters()).unwrap();
    ctx.set_threading(decoder_threading(threads));
    let mut decoder = ctx.decoder().video().unwrap();
    let (mut frames, mut bytes) = (0, Vec::new());
    let mut f = frame::Video::empty();
    let mut drain = |d: &mut ffmpeg_next::decoder::Video, frames: &mut usize| {
        while d.receive_frame(&mut f).is_ok() {
            *frames += 1;
            for p in 0..3 {
                let (w, h) = (f.plane_width(p) as usize, f.plane_height(p) as usize);
                for row in f.data(p).chunks(f.stride(p)).take(h) {
                    bytes.extend_from_slice(&row[..w]);
                }
            }
        }
    };
    for (s, packet) in input.packets() {
        if s.index() == index {
            decoder.send_packet(&packet).unwrap();
            drain(&mut decoder, &mut frames);
        }
    }
    decoder.send_eof().unwrap();
    drain(&mut decoder, &mut frames);
    (frames, bytes)
}

/// Threaded decoding gives the planes (and so the frames) of one-thread
/// decoding, byte for byte: the command line and the page must track the
/// same pixels whatever the thread count.
#[test]
fn threaded_decoding_gives_the_same_bytes() {
    let _g = heavy();
    let demo = Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/demo/proxy.mp4");
    let mut videos = vec![demo];
    videos.extend(sample_videos().into_iter().take(2));
    for path in &videos {
        let (n1, one) = decoded_planes(path, 1);
        assert!(n1 > 1, "{}", path.display());
        for threads in [0, 2, 3] {
            let (n, many) = decoded_planes(path, threads);
            assert_eq!(n, n1, "{} with {threads} threads", path.display());
            assert!(one == many, "{} with {threads} threads", path.display());
        }
        let frames = |threads| {
            let mut src = open_video_with_threads(path, threads).unwrap();
            let mut v = Vec::new();
            while let Some(f) = src.next_frame().unwrap() {
                v.extend_from_slice(&f.data);
            }
            v
        };
        assert!(frames(1) == frames(3), "{}", path.display());
    }
}

/// Tracking from the decoder's planes, which converts only the blocks where
/// the cube can be (`FrameSource::next_picture`, `detect_yuv420`), gives
/// the track of every frame converted whole and pushed as RGB, byte for
/// byte, threaded or not: on the bundled example and, when present, every
/// sample and harder sample video.
#[test]
fn tracking_from_planes_equals_tracking_whole_frames() {
    use proxypose::pipeline::{track_video_with, Parallel, TrackSettings};
    use proxypose_solver::{TrackFile, TrackSession};
    let _g = heavy();
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let mut videos = vec![root.join("assets/demo/proxy.mp4")];
    videos.extend(sample_videos());
    let hard = root.join("../../shared/data/cases-hard");
    if let Ok(dir) = std::fs::read_dir(&hard) {
        let mut v: Vec<PathBuf> = dir
            .map(|e| e.unwrap().path().join("video.mp4"))
            .filter(|p| p.is_file())
            .collect();
        v.sort();
        videos.extend(v);
    } else {
        eprintln!(
            "skipped the harder samples: {} does not exist",
            hard.display()
        );
    }
    let settings = TrackSettings::default();
    for path in &videos {
        let (src, frames) = read_all(path);
        let info = src.info().clone();
        let mut session = TrackSession::new(info.width, info.height, &settings).unwrap();
        for f in &frames {
            session.push(&f.as_frame()).unwrap();
        }
        let whole =
            serde_json::to_string(&TrackFile::from_result(session.finish().unwrap())).unwrap();
        // 3: three detecting threads, so frames wrap round the detectors
        // unevenly, and FFmpeg's frame threads.
        for threads in [1, 0, 3] {
            let run =
                track_video_with(path, &settings, Parallel::threads(threads), |_, _| {}).unwrap();
            let planes = serde_json::to_string(&TrackFile::from_result(&run.result)).unwrap();
            assert!(
                planes == whole,
                "{} with --threads {threads}",
                path.display()
            );
        }
    }
}

/// A frame that fails to decode mid-video stops tracking with that frame's
/// error, whatever the threads: with several detectors the error must still
/// arrive in the failing frame's turn, after every earlier frame was
/// matched, and not as an end of video or another frame's error.
#[test]
fn a_failing_frame_stops_tracking_with_its_error_at_any_thread_count() {
    use proxypose::pipeline::{track_video_with, Parallel, TrackError, TrackSettings};
    let _g = heavy();
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let (_, frames) = read_all(&root.join("assets/demo/proxy.mp4"));
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("frames");
    std::fs::create_dir(&dir).unwrap();
    for (i, f) in frames.iter().take(12).enumerate() {
        let name = dir.join(format!("{:04}.png", i + 1));
        image::save_buffer(
            &name,
            &f.data,
            f.width,
            f.height,
            image::ExtendedColorType::Rgb8,
        )
        .unwrap();
    }
    // Cut short after its header: the folder's size check at opening passes,
    // reading the frame in its turn fails.
    let bad = dir.join("0007.png");
    let png = std::fs::read(&bad).unwrap();
    std::fs::write(&bad, &png[..200]).unwrap();
    for threads in [1, 0, 2, 3] {
        let mut seen = 0;
        let err = track_video_with(
            &dir,
            &TrackSettings::default(),
            Parallel::threads(threads),
            |n, _| seen = n,
        )
        .expect_err("a corrupt frame fails the run");
        let TrackError::Video(err) = err else {
            panic!("--threads {threads}: {err}")
        };
        assert_names(&err, &bad);
        assert_eq!(
            seen, 6,
            "--threads {threads}: frames tracked before the bad one"
        );
    }
}
