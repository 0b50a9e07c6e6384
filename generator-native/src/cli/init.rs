//! `proxypose init`: the canonical first proxy frame of a query pixel.

use std::path::PathBuf;

use anyhow::bail;
use clap::Args;
use nalgebra::Vector2;
use proxypose_solver::{canonical_pose, AntiAlias, Cube, RgbImage};

use super::args::{check_output_file, parse_pixel, parse_size, CameraArgs};
use super::render::AaArg;
use super::Flat;
use crate::video::write_atomic;

/// Arguments of `proxypose init`.
#[derive(Debug, Clone, Args)]
#[command(allow_negative_numbers = true)]
pub struct InitArgs {
    /// The marked pixel, "U,V" in pixels of the frame (x right, y down, pixel
    /// centres at integers): the cube's corner where its three visible faces
    /// meet lands exactly there.
    #[arg(long, value_name = "U,V", value_parser = parse_pixel, allow_hyphen_values = true)]
    pub query: [f64; 2],
    /// Frame size, px, e.g. 512x512.
    #[arg(long, value_name = "WxH", value_parser = parse_size)]
    pub size: (u32, u32),
    /// Focal length.
    #[command(flatten)]
    pub camera: CameraArgs,
    /// Anti-aliasing.
    #[arg(long, value_enum, default_value = "ss2")]
    pub aa: AaArg,
    /// The PNG to write.
    #[arg(long, value_name = "FIRST.png")]
    pub out: PathBuf,
}

/// The canonical first frame of `query` for a `w × h` camera, as PNG bytes.
pub fn first_frame_png(
    k: &proxypose_solver::Intrinsics,
    query: [f64; 2],
    aa: AntiAlias,
) -> anyhow::Result<Vec<u8>> {
    let cube = Cube::for_image(k.height, k.fy);
    let pose = canonical_pose(k, Vector2::new(query[0], query[1]));
    let img: RgbImage = proxypose_solver::render(&cube, &pose, k, aa);
    let buf = image::RgbImage::from_raw(img.width, img.height, img.data)
        .expect("the renderer returns width * height * 3 bytes");
    let mut png = Vec::new();
    buf.write_to(&mut std::io::Cursor::new(&mut png), image::ImageFormat::Png)?;
    Ok(png)
}

pub(super) fn run(a: &InitArgs) -> anyhow::Result<()> {
    let (w, h) = a.size;
    let out = &a.out;
    // A PNG under another name would be misread later, or clobber a video.
    if !out
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("png"))
    {
        bail!(
            "{}: --out must name a .png file (the first frame is written as PNG)",
            out.display()
        );
    }
    let settings = crate::pipeline::TrackSettings {
        camera: a.camera.spec(),
        query: Some(a.query),
        ..Default::default()
    };
    let k = settings.camera.intrinsics(w, h).map_err(|e| {
        anyhow::anyhow!(
            "{}: {}",
            out.display(),
            crate::pipeline::cli_reason(&e, &settings)
        )
    })?;
    if !k.contains(&Vector2::new(a.query[0], a.query[1])) {
        bail!(
            "{}: query pixel ({}, {}) is outside the {w}x{h} image",
            out.display(),
            a.query[0],
            a.query[1]
        );
    }
    check_output_file(out, "PNG")?;
    let png = first_frame_png(&k, a.query, a.aa.into())?;
    write_atomic(out, &png).flat()?;
    println!(
        "wrote {} ({w}x{h}, focal {:.3} px, query ({}, {}))",
        out.display(),
        k.fx,
        a.query[0],
        a.query[1]
    );
    Ok(())
}
