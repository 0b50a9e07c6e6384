//! The model folder's manifest, `manifest.json` (`proxypose.models/1`).
//!
//! ```json
//! {"format": "proxypose.models/1",
//!  "latent": {"channels": 16, "frames": 13, "height": 64, "width": 64},
//!  "scheduler": {"steps": 50, "shift": 5.0, "first_frame_offset": 500.0, "cfg": 3.0},
//!  "graphs": {"velocity": {"file": "dit.onnx",
//!     "inputs": [{"name": "x", "shape": [1, 16, 13, 64, 64], "dtype": "float32"}, ...],
//!     "outputs": [{"name": "velocity", "shape": [1, 16, 13, 64, 64], "dtype": "float32"}]}}}
//! ```
//!
//! The `velocity` graph's inputs are, in this order: proxy latents `x`, source
//! latents `y`, the global timestep, the first frame's timestep and,
//! optionally, the prompt embedding (then `prompt` names its `.npy` file); the
//! names are the graph's own.
//!
//! A folder that `proxypose generate` can use also has `video` (the working
//! resolution and frame count) and three VAE graphs: `encoder` (a clip
//! `[1, 3, F, H, W]` in [−1, 1] → latents), `first_frame_encoder` (one frame
//! `[1, 3, 1, H, W]` → one latent frame) and `decoder` (latents → clip). The
//! latents the graphs exchange are normalised (`(z − mean) / std` per
//! channel) inside the graphs, unless `latent_normalization` gives `mean` and
//! `std`, which are then applied here. A latent tensor may have any shape with the latent's
//! element count (e.g. a leading batch of 1); a timestep has one element. Paths
//! are relative to the manifest's folder. Unknown top-level fields are
//! allowed (notes, graphs for later stages); unknown fields inside the known
//! objects are refused, because there they are most likely misspellings.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::Deserialize;

use super::sampler::DEFAULT_CFG;
use super::schedule::{DEFAULT_FIRST_FRAME_OFFSET, DEFAULT_SHIFT, DEFAULT_STEPS};
use super::{GenerateError, Result};

/// The `format` a manifest must declare.
pub const FORMAT: &str = "proxypose.models/1";
/// File name looked for when a folder is given.
pub const FILE_NAME: &str = "manifest.json";
/// Name of the velocity (DiT) graph in `graphs`.
pub const VELOCITY: &str = "velocity";
/// Name of the VAE encoder of the source clip.
pub const ENCODER: &str = "encoder";
/// Name of the VAE encoder of the first proxy frame alone.
pub const FIRST_FRAME_ENCODER: &str = "first_frame_encoder";
/// Name of the VAE decoder.
pub const DECODER: &str = "decoder";

/// Element type of a tensor.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum DType {
    /// IEEE binary32.
    Float32,
    /// IEEE binary16.
    Float16,
    /// bfloat16.
    Bfloat16,
    /// Signed 64-bit integer.
    Int64,
}

impl DType {
    /// The manifest's spelling.
    pub fn name(self) -> &'static str {
        match self {
            DType::Float32 => "float32",
            DType::Float16 => "float16",
            DType::Bfloat16 => "bfloat16",
            DType::Int64 => "int64",
        }
    }
}

/// One graph input or output.
#[derive(Debug, Clone, PartialEq, Eq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TensorSpec {
    /// The graph's name for it.
    pub name: String,
    /// Fixed shape; `[]` for a scalar.
    pub shape: Vec<usize>,
    /// Element type.
    pub dtype: DType,
}

impl TensorSpec {
    /// Number of elements.
    pub fn len(&self) -> usize {
        self.shape.iter().product()
    }

    /// True when a dimension is 0.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// One ONNX graph of the model folder.
#[derive(Debug, Clone, PartialEq, Eq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GraphSpec {
    /// The `.onnx` file, relative to the manifest's folder.
    pub file: PathBuf,
    /// Inputs, in the order the graph's role defines.
    pub inputs: Vec<TensorSpec>,
    /// Outputs.
    pub outputs: Vec<TensorSpec>,
}

/// Latent tensor shape `[C, F, H, W]`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LatentShape {
    /// Latent channels (16 for the Wan 2.1 VAE).
    pub channels: usize,
    /// Latent frames (13 for 49 video frames).
    pub frames: usize,
    /// Latent rows (image height / 8).
    pub height: usize,
    /// Latent columns (image width / 8).
    pub width: usize,
}

impl LatentShape {
    /// `[C, F, H, W]`.
    pub fn dims(&self) -> [usize; 4] {
        [self.channels, self.frames, self.height, self.width]
    }

    /// Number of elements.
    pub fn len(&self) -> usize {
        self.dims().iter().product()
    }

    /// True when a dimension is 0.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// Scheduler and guidance settings; missing fields take the released
/// pipeline's values.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SchedulerSettings {
    /// Sampling steps.
    pub steps: usize,
    /// Timestep shift.
    pub shift: f32,
    /// First-frame offset, timesteps (of 1000).
    pub first_frame_offset: f32,
    /// Classifier-free guidance scale.
    pub cfg: f32,
}

impl Default for SchedulerSettings {
    fn default() -> Self {
        SchedulerSettings {
            steps: DEFAULT_STEPS,
            shift: DEFAULT_SHIFT,
            first_frame_offset: DEFAULT_FIRST_FRAME_OFFSET,
            cfg: DEFAULT_CFG,
        }
    }
}

/// The pixel side of the model: what the VAE encoder takes and the decoder
/// returns.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VideoSpec {
    /// Frame width, px (512 for the real model).
    pub width: usize,
    /// Frame height, px.
    pub height: usize,
    /// Frames per clip (49).
    pub frames: usize,
}

impl VideoSpec {
    /// Values in one RGB clip `[3, F, H, W]`.
    pub fn clip_len(&self) -> usize {
        3 * self.frames * self.height * self.width
    }

    /// Values in one RGB frame `[3, H, W]`.
    pub fn frame_len(&self) -> usize {
        3 * self.height * self.width
    }
}

/// The prompt embedding file (NumPy `.npy`, little-endian float32, C order).
#[derive(Debug, Clone, PartialEq, Eq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PromptSpec {
    /// The `.npy` file, relative to the manifest's folder.
    pub file: PathBuf,
    /// Its shape, e.g. `[1, 512, 4096]` for Wan's T5 embedding.
    pub shape: Vec<usize>,
    /// Element type (float32).
    pub dtype: DType,
}

/// Per-channel latent normalisation applied outside the graphs.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LatentNormalization {
    /// Channel means (one per latent channel).
    pub mean: Vec<f32>,
    /// Channel standard deviations.
    pub std: Vec<f32>,
}

#[derive(Deserialize)]
struct Raw {
    format: String,
    latent: LatentShape,
    #[serde(default)]
    scheduler: SchedulerSettings,
    graphs: BTreeMap<String, GraphSpec>,
    #[serde(default)]
    video: Option<VideoSpec>,
    #[serde(default)]
    prompt: Option<PromptSpec>,
    #[serde(default)]
    latent_normalization: Option<LatentNormalization>,
}

/// A loaded and checked manifest.
#[derive(Debug, Clone, PartialEq)]
pub struct Manifest {
    /// The manifest file.
    pub path: PathBuf,
    /// Latent shape.
    pub latent: LatentShape,
    /// Scheduler settings.
    pub scheduler: SchedulerSettings,
    /// Graphs by role.
    pub graphs: BTreeMap<String, GraphSpec>,
    /// Working resolution and clip length (needed to generate).
    pub video: Option<VideoSpec>,
    /// The prompt embedding, when the velocity graph takes one.
    pub prompt: Option<PromptSpec>,
    /// Latent normalisation to apply outside the graphs; `None`: inside them.
    pub latent_normalization: Option<LatentNormalization>,
}

impl Manifest {
    /// Reads and checks `path`, a manifest file or a folder holding
    /// `manifest.json`; every graph file must exist.
    pub fn load(path: &Path) -> Result<Self> {
        let file = if path.is_dir() {
            path.join(FILE_NAME)
        } else {
            path.to_path_buf()
        };
        let text = std::fs::read_to_string(&file).map_err(|e| GenerateError::Manifest {
            path: file.clone(),
            msg: format!("cannot read: {e}"),
        })?;
        Self::from_json(&text, &file)
    }

    /// Parses and checks manifest text that belongs at `path` (graph files
    /// are looked up next to it).
    pub fn from_json(text: &str, path: &Path) -> Result<Self> {
        let err = |msg: String| GenerateError::Manifest {
            path: path.to_path_buf(),
            msg,
        };
        let raw: Raw = serde_json::from_str(text).map_err(|e| err(e.to_string()))?;
        let m = Manifest {
            path: path.to_path_buf(),
            latent: raw.latent,
            scheduler: raw.scheduler,
            graphs: raw.graphs,
            video: raw.video,
            prompt: raw.prompt,
            latent_normalization: raw.latent_normalization,
        };
        if raw.format != FORMAT {
            return Err(err(format!(
                "format is \"{}\", this version reads \"{FORMAT}\"",
                raw.format
            )));
        }
        m.check().map_err(err)?;
        Ok(m)
    }

    /// Folder the graph files are relative to.
    pub fn dir(&self) -> &Path {
        self.path.parent().unwrap_or(Path::new("."))
    }

    /// Path of a graph's file.
    pub fn graph_path(&self, graph: &GraphSpec) -> PathBuf {
        self.dir().join(&graph.file)
    }

    /// The velocity graph (present in every checked manifest).
    pub fn velocity(&self) -> &GraphSpec {
        &self.graphs[VELOCITY]
    }

    /// Checks that the folder has everything `proxypose generate` needs (the
    /// video size, the three VAE graphs) and that their shapes agree with the
    /// latent; returns the video size.
    pub fn check_generation(&self) -> Result<VideoSpec> {
        let err = |msg: String| GenerateError::Manifest {
            path: self.path.clone(),
            msg,
        };
        let v = self.video.ok_or_else(|| {
            err("no \"video\" (width, height, frames): this folder cannot generate".into())
        })?;
        if v.width == 0 || v.height == 0 || v.frames == 0 {
            return Err(err(format!("video: every field must be ≥ 1, got {v:?}")));
        }
        let l = self.latent;
        let frame_latent = l.channels * l.height * l.width;
        let roles = [
            (
                ENCODER,
                v.clip_len(),
                l.len(),
                "the clip [1, 3, F, H, W]",
                "the latents",
            ),
            (
                FIRST_FRAME_ENCODER,
                v.frame_len(),
                frame_latent,
                "one frame [1, 3, 1, H, W]",
                "one latent frame [1, C, 1, h, w]",
            ),
            (
                DECODER,
                l.len(),
                v.clip_len(),
                "the latents",
                "the clip [1, 3, F, H, W]",
            ),
        ];
        for (role, n_in, n_out, what_in, what_out) in roles {
            let Some(g) = self.graphs.get(role) else {
                return Err(err(format!(
                    "graphs: no \"{role}\" graph (needed to generate)"
                )));
            };
            let at = format!("graphs.{role}");
            if g.inputs.len() != 1 || g.outputs.len() != 1 {
                return Err(err(format!(
                    "{at}: takes one input and returns one output, {} and {} listed",
                    g.inputs.len(),
                    g.outputs.len()
                )));
            }
            for (kind, t, want, what) in [
                ("inputs[0]", &g.inputs[0], n_in, what_in),
                ("outputs[0]", &g.outputs[0], n_out, what_out),
            ] {
                if t.len() != want {
                    return Err(err(format!(
                        "{at}.{kind} (\"{}\"): shape {:?} has {} elements, {what} has {want} \
                         (video {}x{}x{} frames, latent {:?})",
                        t.name,
                        t.shape,
                        t.len(),
                        v.width,
                        v.height,
                        v.frames,
                        l.dims()
                    )));
                }
                if t.dtype != DType::Float32 {
                    return Err(err(format!(
                        "{at}.{kind} (\"{}\"): dtype {} is not supported yet, use float32",
                        t.name,
                        t.dtype.name()
                    )));
                }
            }
        }
        if let Some(n) = &self.latent_normalization {
            if n.mean.len() != l.channels || n.std.len() != l.channels {
                return Err(err(format!(
                    "latent_normalization: {} means and {} stds for {} channels",
                    n.mean.len(),
                    n.std.len(),
                    l.channels
                )));
            }
            if n.std.iter().any(|s| !(s.is_finite() && *s > 0.0))
                || n.mean.iter().any(|m| !m.is_finite())
            {
                return Err(err(
                    "latent_normalization: std must be > 0 and mean finite".into()
                ));
            }
        }
        Ok(v)
    }

    /// Reads the prompt embedding named by `prompt` as flat row-major values.
    pub fn load_prompt(&self) -> Result<Vec<f32>> {
        let Some(p) = &self.prompt else {
            return Err(GenerateError::Manifest {
                path: self.path.clone(),
                msg: "the velocity graph takes a prompt embedding but no \"prompt\" is named"
                    .into(),
            });
        };
        let file = self.dir().join(&p.file);
        let (shape, data) = super::npy::read_f32(&file)?;
        if shape != p.shape {
            return Err(GenerateError::Manifest {
                path: self.path.clone(),
                msg: format!(
                    "prompt: {} has shape {shape:?}, the manifest says {:?}",
                    file.display(),
                    p.shape
                ),
            });
        }
        Ok(data)
    }

    fn check(&self) -> std::result::Result<(), String> {
        let l = self.latent;
        if l.is_empty() {
            return Err(format!(
                "latent: every dimension must be ≥ 1, got {:?}",
                l.dims()
            ));
        }
        let s = self.scheduler;
        if s.steps == 0 {
            return Err("scheduler.steps must be ≥ 1".into());
        }
        if !(s.shift.is_finite() && s.shift > 0.0) {
            return Err(format!("scheduler.shift must be > 0, got {}", s.shift));
        }
        if !(s.first_frame_offset.is_finite() && s.first_frame_offset >= 0.0) {
            return Err(format!(
                "scheduler.first_frame_offset must be ≥ 0, got {}",
                s.first_frame_offset
            ));
        }
        if !s.cfg.is_finite() {
            return Err(format!("scheduler.cfg must be a number, got {}", s.cfg));
        }
        for (role, g) in &self.graphs {
            let at = format!("graphs.{role}");
            let file = self.graph_path(g);
            if !file.is_file() {
                return Err(format!("{at}.file: {} does not exist", file.display()));
            }
            let mut names = std::collections::HashSet::new();
            for (kind, list) in [("inputs", &g.inputs), ("outputs", &g.outputs)] {
                for (i, t) in list.iter().enumerate() {
                    if t.name.is_empty() {
                        return Err(format!("{at}.{kind}[{i}]: empty name"));
                    }
                    if !names.insert(t.name.as_str()) {
                        return Err(format!("{at}.{kind}[{i}]: name \"{}\" used twice", t.name));
                    }
                }
            }
        }
        let Some(v) = self.graphs.get(VELOCITY) else {
            return Err(format!("graphs: no \"{VELOCITY}\" graph"));
        };
        let at = format!("graphs.{VELOCITY}");
        const ROLES: [&str; 5] = [
            "x (proxy latents)",
            "y (source latents)",
            "timestep",
            "first-frame timestep",
            "prompt embedding",
        ];
        let want_inputs = if self.prompt.is_some() { 5 } else { 4 };
        if v.inputs.len() != want_inputs {
            return Err(format!(
                "{at}.inputs: {} listed, the velocity graph takes {want_inputs}: {}{}",
                v.inputs.len(),
                ROLES[..want_inputs].join(", "),
                if want_inputs == 4 {
                    " (and the prompt embedding when the manifest names a \"prompt\")"
                } else {
                    ""
                }
            ));
        }
        if let Some(p) = &self.prompt {
            let file = self.dir().join(&p.file);
            if !file.is_file() {
                return Err(format!("prompt.file: {} does not exist", file.display()));
            }
            if p.dtype != DType::Float32 {
                return Err(format!(
                    "prompt.dtype: {} is not supported yet, use float32",
                    p.dtype.name()
                ));
            }
        }
        if v.outputs.len() != 1 {
            return Err(format!(
                "{at}.outputs: {} listed, the velocity graph has 1 (the velocity)",
                v.outputs.len()
            ));
        }
        let checks = v
            .inputs
            .iter()
            .zip(ROLES)
            .enumerate()
            .map(|(i, (t, role))| (format!("{at}.inputs[{i}]"), t, role, i))
            .chain(std::iter::once((
                format!("{at}.outputs[0]"),
                &v.outputs[0],
                "velocity",
                0,
            )));
        let prompt_len = self.prompt.as_ref().map_or(0, |p| p.shape.iter().product());
        for (at, t, role, i) in checks {
            let latent = i < 2;
            let want = match i {
                0 | 1 => l.len(),
                4 => prompt_len,
                _ => 1,
            };
            if t.len() != want {
                return Err(format!(
                    "{at} (\"{}\", {role}): shape {:?} has {} elements, expected {want}{}",
                    t.name,
                    t.shape,
                    t.len(),
                    if latent {
                        format!(" (latent {:?})", l.dims())
                    } else if i == 4 {
                        " (the prompt's shape)".to_string()
                    } else {
                        String::new()
                    }
                ));
            }
            if t.dtype != DType::Float32 {
                return Err(format!(
                    "{at} (\"{}\", {role}): dtype {} is not supported yet, use float32",
                    t.name,
                    t.dtype.name()
                ));
            }
        }
        Ok(())
    }
}
