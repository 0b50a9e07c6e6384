//! Proxy generation: the Wan flow-matching sampler and its ONNX Runtime model.
//!
//! docs/conventions.md, Generation, fixes the maths; docs/generation.md gives
//! the commands and the model folder. The parts: the scheduler ([`schedule`]),
//! the sampling loop with classifier-free guidance over any
//! [`sampler::Velocity`] model ([`sampler`]), the model folder's manifest
//! ([`manifest`]), graphs run through `ort` ([`onnx`]), video preparation and
//! the canonical first frame ([`prep`]), the VAE graphs ([`vae`]), the focal
//! length from a Depth Anything 3 result ([`da3`]), NumPy files ([`npy`]) and
//! one run end to end ([`run`]); the command line is `cli/generate.rs`.
//!
//! Latents are `ndarray` `f32` arrays `[C, F, H, W]`: channels, latent frames,
//! height, width (16 × 13 × 64 × 64 for 49 frames of 512 × 512).

use std::path::PathBuf;

pub mod da3;
pub mod manifest;
pub mod npy;
pub mod onnx;
pub mod points;
pub mod prep;
pub mod run;
pub mod sampler;
pub mod schedule;
pub mod vae;

/// What can go wrong while setting up or running generation. Messages are
/// written for the user who made the model folder.
#[derive(Debug, thiserror::Error)]
pub enum GenerateError {
    /// The manifest cannot be read, parsed, or is inconsistent.
    #[error("{}: {msg}", path.display())]
    Manifest {
        /// The manifest file.
        path: PathBuf,
        /// What is wrong, naming the field.
        msg: String,
    },
    /// The ONNX Runtime shared library cannot be found or loaded.
    #[error("ONNX Runtime: {0}")]
    Runtime(String),
    /// A graph cannot be loaded or does not match its manifest entry.
    #[error("{}: {msg}", path.display())]
    Graph {
        /// The graph file.
        path: PathBuf,
        /// What is wrong, naming the input or output.
        msg: String,
    },
    /// Arguments that do not fit together (shapes, settings).
    #[error("{0}")]
    Invalid(String),
    /// The velocity model failed while running.
    #[error("velocity model: {0}")]
    Model(String),
}

/// Result with [`GenerateError`].
pub type Result<T> = std::result::Result<T, GenerateError>;
