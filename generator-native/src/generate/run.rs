//! One generation run, from a source video to proxy frames: open the model
//! folder, crop and resize the clip around the query, render and encode the
//! canonical first proxy frame, encode the clip, sample, decode. And the way
//! back: a track of the proxy expressed in the source video's camera.

use std::path::{Path, PathBuf};
use std::time::Instant;

use nalgebra::Vector2;
use proxypose_solver::{CropResize, Intrinsics, RgbImage};

use super::manifest::Manifest;
use super::onnx::{OnnxVelocity, Runtime, SessionOptions};
use super::prep::{clip_frame, first_proxy_frame, frame_tensor, read_clip, ShortClip};
use super::sampler::Sampler;
use super::schedule::Schedule;
use super::vae::Vae;
use super::{da3, GenerateError, Result};
use crate::video::open_video;

/// How the camera's focal length is known.
#[derive(Debug, Clone, PartialEq)]
pub enum CameraChoice {
    /// Horizontal field of view of the square crop the model sees, degrees
    /// (45: the camera the model was trained with).
    CropFovDeg(f64),
    /// Focal length of the source video, source px.
    SourceFocalPx(f64),
    /// A Depth Anything 3 `.npz` of the source video ([`da3`]).
    Da3(PathBuf),
}

/// Where the proxy camera's principal point is (the solver's rule, shared
/// with the page).
pub use proxypose_solver::PrincipalPointRule as PrincipalPoint;

impl Default for CameraChoice {
    fn default() -> Self {
        CameraChoice::CropFovDeg(proxypose_solver::camera::DEFAULT_FOV_DEG)
    }
}

/// Everything a run needs.
#[derive(Debug, Clone)]
pub struct GenerateRequest {
    /// Source video or frame folder.
    pub video: PathBuf,
    /// The marked pixel, source px.
    pub query: [f64; 2],
    /// Model folder or its manifest.
    pub models: PathBuf,
    /// The camera.
    pub camera: CameraChoice,
    /// The proxy camera's principal point.
    pub principal_point: PrincipalPoint,
    /// What to do with a video shorter than the model's clip.
    pub short: ShortClip,
    /// Keep the model's inputs ([`Generated::inputs`]).
    pub keep_inputs: bool,
    /// Frames to generate (at most the model's clip length); `None`: the
    /// model's.
    pub frames: Option<usize>,
    /// Source frames to skip before the clip (0: start at the first).
    pub start: usize,
    /// Sampling steps; `None`: the manifest's; 0: prepare the inputs only
    /// (no model, no ONNX Runtime).
    pub steps: Option<usize>,
    /// Guidance scale; `None`: the manifest's.
    pub cfg: Option<f32>,
    /// First-frame noise-schedule offset, timesteps; `None`: the manifest's.
    pub noise_offset: Option<f32>,
    /// Seed of the initial noise.
    pub seed: u64,
    /// Execution provider and threads.
    pub session: SessionOptions,
    /// The ONNX Runtime library (else `$ORT_DYLIB_PATH`).
    pub ort_lib: Option<PathBuf>,
}

/// What a run is doing, for progress displays.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Stage {
    /// Loading the graphs.
    Loading,
    /// Reading source frames: done, of total.
    Reading(usize, usize),
    /// VAE encoding.
    Encoding,
    /// Sampling step done, of total.
    Step(usize, usize),
    /// VAE decoding.
    Decoding,
}

/// Seconds spent per stage.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct GenerateTiming {
    /// Opening the folder and the sessions.
    pub load_s: f64,
    /// Decoding and preparing the source clip.
    pub read_s: f64,
    /// VAE encoding (clip and first frame).
    pub encode_s: f64,
    /// Sampling.
    pub sample_s: f64,
    /// VAE decoding.
    pub decode_s: f64,
}

/// What the model is given: the clip as the VAE encoder receives it (RGB8
/// after crop and resize) and the canonical first proxy frame.
#[derive(Debug, Clone)]
pub struct Inputs {
    /// The source frames read, cropped and resized (padding not repeated).
    pub clip: Vec<RgbImage>,
    /// The canonical first proxy frame.
    pub first_proxy_frame: RgbImage,
}

/// A generated proxy clip and the cameras that relate it to its source.
#[derive(Debug, Clone)]
pub struct Generated {
    /// The proxy frames (as many as were asked for and the video had; none
    /// when the run prepared the inputs only).
    pub frames: Vec<RgbImage>,
    /// The model's inputs, when asked for.
    pub inputs: Option<Inputs>,
    /// The proxy video's camera (the crop's intrinsics).
    pub proxy_camera: Intrinsics,
    /// The source video's camera.
    pub source_camera: Intrinsics,
    /// The crop from source to proxy pixels.
    pub crop: CropResize,
    /// The query in proxy pixels.
    pub proxy_query: [f64; 2],
    /// Frames per second of the source (24 where it does not say).
    pub fps: f64,
    /// Source frames used; the clip was padded past them.
    pub frames_read: usize,
    /// Sampling steps run.
    pub steps: usize,
    /// Guidance scale used.
    pub cfg: f32,
    /// Where the time went.
    pub timing: GenerateTiming,
}

impl Generated {
    /// The crop, cameras and query of this proxy.
    pub fn geometry(&self) -> ProxyGeometry {
        ProxyGeometry {
            crop: self.crop,
            source_camera: self.source_camera,
            proxy_camera: self.proxy_camera,
            proxy_query: self.proxy_query,
        }
    }
}

/// The source and proxy cameras for a `width × height` source cropped with
/// `crop`: the focal length from `choice`, the proxy's principal point by
/// `pp`, and a source camera that maps onto the proxy camera through the
/// crop (`source.through(crop) == proxy` up to rounding), so that poses are
/// the same in both.
pub fn cameras(
    choice: &CameraChoice,
    pp: PrincipalPoint,
    width: u32,
    height: u32,
    crop: &CropResize,
) -> Result<(Intrinsics, Intrinsics)> {
    let (focal, centre) = resolve_camera(choice, width, height)?;
    proxypose_solver::proxy_geometry::proxy_cameras((width, height), crop, focal, pp, centre)
        .map_err(|e| GenerateError::Invalid(format!("{}: {e}", camera_name(choice))))
}

/// The model's sessions kept between runs of one process, so that a batch or
/// the windows of a long video pay the loading (minutes for the 14B
/// transformer) once. It holds the sessions of one model folder and session
/// configuration; a run that asks for another replaces them.
#[derive(Default)]
pub struct ModelCache {
    loaded: Option<LoadedModels>,
    loads: usize,
}

struct LoadedModels {
    manifest: PathBuf,
    session: SessionOptions,
    ort_lib: Option<PathBuf>,
    vae: Vae,
    velocity: OnnxVelocity,
}

impl ModelCache {
    /// An empty cache: the first run loads.
    pub fn new() -> Self {
        Self::default()
    }

    /// How many times sessions were opened: `proxypose batch` reports it, so
    /// that a shard that reloaded the model for every job is seen.
    pub fn loads(&self) -> usize {
        self.loads
    }

    fn get(
        &mut self,
        manifest: &Manifest,
        session: SessionOptions,
        ort_lib: Option<&Path>,
    ) -> Result<(&mut Vae, &mut OnnxVelocity)> {
        let same = self.loaded.as_ref().is_some_and(|l| {
            l.manifest == manifest.path && l.session == session && l.ort_lib.as_deref() == ort_lib
        });
        if !same {
            // Drop the old sessions first: two 14B transformers do not fit
            // on one GPU.
            self.loaded = None;
            let runtime = Runtime::from_env(ort_lib)?;
            let vae = Vae::open(&runtime, manifest, session)?;
            let velocity = OnnxVelocity::open(&runtime, manifest, session)?;
            self.loads += 1;
            self.loaded = Some(LoadedModels {
                manifest: manifest.path.clone(),
                session,
                ort_lib: ort_lib.map(Path::to_path_buf),
                vae,
                velocity,
            });
        }
        let l = self.loaded.as_mut().expect("loaded above");
        Ok((&mut l.vae, &mut l.velocity))
    }
}

pub use proxypose_solver::ProxyGeometry;

/// The geometry of a `size × size` proxy of a `width × height` source
/// queried at `query` (source px): the solver's [`ProxyGeometry::new`] with
/// the focal length and principal point `choice` gives. `what` names the
/// source in the error of a query outside it.
pub fn proxy_geometry(
    what: &Path,
    choice: &CameraChoice,
    pp: PrincipalPoint,
    (width, height): (u32, u32),
    query: [f64; 2],
    size: u32,
) -> Result<ProxyGeometry> {
    // The query is checked first: its error names the video, the camera's
    // the option it came from.
    proxypose_solver::proxy_geometry::check_query((width, height), query)
        .map_err(|e| GenerateError::Invalid(format!("{}: {}", what.display(), e.reason())))?;
    let (focal, centre) = resolve_camera(choice, width, height)?;
    ProxyGeometry::new((width, height), query, size, focal, pp, centre)
        .map_err(|e| GenerateError::Invalid(format!("{}: {e}", camera_name(choice))))
}

/// What names a camera choice in its errors.
fn camera_name(choice: &CameraChoice) -> String {
    match choice {
        CameraChoice::SourceFocalPx(f) => format!("--focal {f}"),
        CameraChoice::CropFovDeg(d) => format!("--fov-deg {d}"),
        CameraChoice::Da3(path) => format!("{} (focal length)", path.display()),
    }
}

/// The focal length and, with DA3, the source's principal point (source
/// px) that `choice` gives. DA3: frame 0's camera, as the released pipeline
/// takes it, with fx and fy averaged (the project's cameras have square
/// pixels).
fn resolve_camera(
    choice: &CameraChoice,
    width: u32,
    height: u32,
) -> Result<(proxypose_solver::SourceFocal, Option<[f64; 2]>)> {
    use proxypose_solver::SourceFocal;
    Ok(match choice {
        CameraChoice::SourceFocalPx(f) => (SourceFocal::Px(*f), None),
        CameraChoice::CropFovDeg(d) => (SourceFocal::CropFovDeg(*d), None),
        CameraChoice::Da3(path) => {
            let [fx, fy, cx, cy] = da3::focal_from_da3(path, width, height)?.frame0;
            (SourceFocal::Px(0.5 * (fx + fy)), Some([cx, cy]))
        }
    })
}

/// Runs one generation, loading the model for this run only (see
/// [`generate_cached`] to keep it between runs).
pub fn generate(req: &GenerateRequest, progress: impl FnMut(Stage)) -> Result<Generated> {
    generate_cached(req, &mut ModelCache::new(), progress)
}

/// Runs one generation with the sessions in `cache`, loading them there
/// when it holds none for this model folder and session configuration;
/// `progress` hears about each stage. With `steps` 0 it prepares the inputs
/// only: no graph is opened and ONNX Runtime is not needed.
pub fn generate_cached(
    req: &GenerateRequest,
    cache: &mut ModelCache,
    mut progress: impl FnMut(Stage),
) -> Result<Generated> {
    let t0 = Instant::now();
    progress(Stage::Loading);
    let manifest = Manifest::load(&req.models)?;
    let spec = manifest.check_generation()?;
    if spec.width != spec.height {
        return Err(GenerateError::Manifest {
            path: manifest.path.clone(),
            msg: format!(
                "video: {}x{} is not square; the proxy is generated on a square crop",
                spec.width, spec.height
            ),
        });
    }
    let frames = req.frames.unwrap_or(spec.frames);
    if frames == 0 || frames > spec.frames {
        return Err(GenerateError::Invalid(format!(
            "--frames {frames}: this model folder generates clips of {} frames (its graphs \
             have fixed shapes); ask for 1 to {}",
            spec.frames, spec.frames
        )));
    }
    let settings = manifest.scheduler;
    let steps = req.steps.unwrap_or(settings.steps);
    let cfg = req.cfg.unwrap_or(settings.cfg);
    let offset = req.noise_offset.unwrap_or(settings.first_frame_offset);
    let sampler = if steps == 0 {
        None
    } else {
        Some(Sampler::new(
            Schedule::new(steps, settings.shift, offset)?,
            cfg,
        )?)
    };

    let mut source = open_video(&req.video).map_err(|e| GenerateError::Invalid(e.to_string()))?;
    let info = source.info().clone();
    let geometry = proxy_geometry(
        &req.video,
        &req.camera,
        req.principal_point,
        (info.width, info.height),
        req.query,
        spec.width as u32,
    )?;
    let ProxyGeometry {
        crop,
        source_camera,
        proxy_camera,
        proxy_query,
    } = geometry;
    let pq = Vector2::new(proxy_query[0], proxy_query[1]);

    let models = match &sampler {
        None => None,
        Some(_) => Some(cache.get(&manifest, req.session, req.ort_lib.as_deref())?),
    };
    let mut timing = GenerateTiming {
        load_s: t0.elapsed().as_secs_f64(),
        ..Default::default()
    };

    let t = Instant::now();
    let mut clip = read_clip(
        source.as_mut(),
        &crop,
        req.start,
        spec.frames,
        req.short,
        req.keep_inputs,
        |n| progress(Stage::Reading(n, spec.frames)),
    )?;
    drop(source);
    timing.read_s = t.elapsed().as_secs_f64();
    let first = first_proxy_frame(&proxy_camera, pq);
    let frames_read = clip.frames_read;

    let mut out = vec![];
    if let (Some(sampler), Some((vae, velocity))) = (&sampler, models) {
        let t = Instant::now();
        progress(Stage::Encoding);
        let first_latent = vae.encode_first(&frame_tensor(&first))?;
        let y = vae.encode_clip(&clip.data)?;
        timing.encode_s = t.elapsed().as_secs_f64();

        let t = Instant::now();
        let total = sampler.schedule().len();
        let x = sampler.sample(velocity, &y, first_latent.view(), req.seed, |s, _| {
            progress(Stage::Step(s.index + 1, total))
        })?;
        timing.sample_s = t.elapsed().as_secs_f64();

        let t = Instant::now();
        progress(Stage::Decoding);
        let video = vae.decode(&x)?;
        let n = frames.min(frames_read);
        out = (0..n)
            .map(|f| {
                clip_frame(
                    &video,
                    spec.frames,
                    f,
                    spec.width as u32,
                    spec.height as u32,
                )
            })
            .collect();
        timing.decode_s = t.elapsed().as_secs_f64();
    }
    let inputs = req.keep_inputs.then(|| Inputs {
        clip: std::mem::take(&mut clip.images),
        first_proxy_frame: first,
    });

    Ok(Generated {
        frames: out,
        inputs,
        proxy_camera,
        source_camera,
        crop,
        proxy_query: [pq.x, pq.y],
        fps: crate::pipeline::frame_rate(&info).fps(),
        frames_read,
        steps,
        cfg,
        timing,
    })
}

/// A track of the proxy video expressed in the source video's camera: the
/// solver's, so that the page's re-solve maps it back the same way.
pub use proxypose_solver::proxy_geometry::track_in_source;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn crop_fov_is_the_proxy_fov() {
        let crop = CropResize::square_around(1920, 1080, Vector2::new(1500.0, 300.0), 512).unwrap();
        let fov = CameraChoice::CropFovDeg(45.0);
        let geo = PrincipalPoint::SourceCentre;
        let (s, p) = cameras(&fov, geo, 1920, 1080, &crop).unwrap();
        assert!((p.fov_deg() - 45.0).abs() < 1e-9);
        assert!((s.fx * crop.scale().0 - p.fx).abs() < 1e-9);
        assert_eq!((s.cx, s.cy), (960.0, 540.0));
        // The geometric principal point follows the crop: the source centre.
        let c = crop.forward(&Vector2::new(960.0, 540.0));
        assert!((p.cx - c.x).abs() < 1e-12 && (p.cy - c.y).abs() < 1e-12);
        // The released one is the crop's centre, and the source camera
        // follows it back.
        let (s, p) = cameras(&fov, PrincipalPoint::Released, 1920, 1080, &crop).unwrap();
        assert_eq!((p.cx, p.cy, p.width), (256.0, 256.0, 512));
        let back = s.through(&crop);
        assert!((back.cx - 256.0).abs() < 1e-9 && (back.cy - 256.0).abs() < 1e-9);
        assert!((back.fx - p.fx).abs() < 1e-9);
        // DA3: frame 0's camera; its principal point mapped as the released
        // code maps it, (c − x0) · s.
        let dir = tempfile::tempdir().unwrap();
        let npz = dir.path().join("da3.npz");
        let mut w = ndarray_npy::NpzWriter::new(std::fs::File::create(&npz).unwrap());
        let mut k = ndarray::Array3::<f32>::zeros((2, 3, 3));
        for (f, fx) in [(0, 500.0), (1, 700.0)] {
            k[[f, 0, 0]] = fx;
            k[[f, 1, 1]] = fx;
            k[[f, 0, 2]] = 250.0;
            k[[f, 1, 2]] = 130.0;
            k[[f, 2, 2]] = 1.0;
        }
        w.add_array("intrinsics", &k).unwrap();
        w.add_array("depth", &ndarray::Array3::<f32>::ones((2, 270, 480)))
            .unwrap();
        w.finish().unwrap();
        let da3 = CameraChoice::Da3(npz);
        let (s, p) = cameras(&da3, PrincipalPoint::Released, 1920, 1080, &crop).unwrap();
        let sc = 512.0 / 1080.0;
        assert!((s.fx - 2000.0).abs() < 1e-9 && (p.fx - 2000.0 * sc).abs() < 1e-9);
        assert!((p.cx - (1000.0 - 840.0) * sc).abs() < 1e-9, "{p:?}");
        assert!((p.cy - 520.0 * sc).abs() < 1e-9, "{p:?}");
        let (_, p) = cameras(&da3, PrincipalPoint::CropCentre, 1920, 1080, &crop).unwrap();
        assert_eq!((p.cx, p.cy), (256.0, 256.0));
        let (s, _) = cameras(&CameraChoice::SourceFocalPx(1500.0), geo, 1920, 1080, &crop).unwrap();
        assert_eq!(s.fx, 1500.0);
        assert!(cameras(&CameraChoice::SourceFocalPx(-3.0), geo, 1920, 1080, &crop).is_err());
    }
}
