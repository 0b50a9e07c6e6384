//! The Wan VAE graphs of the model folder: the source clip's encoder, the
//! first proxy frame's encoder and the decoder, with the latent
//! normalisation applied here when the manifest gives it (otherwise the
//! graphs apply it).

use ndarray::{Array3, Array4};

use super::manifest::{
    LatentNormalization, LatentShape, Manifest, VideoSpec, DECODER, ENCODER, FIRST_FRAME_ENCODER,
};
use super::onnx::{Graph, Runtime, SessionOptions};
use super::{GenerateError, Result};

/// The three VAE graphs in ONNX Runtime sessions.
#[derive(Debug)]
pub struct Vae {
    encoder: Graph,
    first: Graph,
    decoder: Graph,
    norm: Option<LatentNormalization>,
    latent: LatentShape,
    video: VideoSpec,
}

impl Vae {
    /// Opens the VAE graphs of `manifest` (checked with
    /// [`Manifest::check_generation`]).
    pub fn open(runtime: &Runtime, manifest: &Manifest, options: SessionOptions) -> Result<Self> {
        let video = manifest.check_generation()?;
        Ok(Vae {
            encoder: Graph::open(runtime, manifest, ENCODER, options)?,
            first: Graph::open(runtime, manifest, FIRST_FRAME_ENCODER, options)?,
            decoder: Graph::open(runtime, manifest, DECODER, options)?,
            norm: manifest.latent_normalization.clone(),
            latent: manifest.latent,
            video,
        })
    }

    /// Applies `f(value, mean, std)` to every value of `z`, laid out
    /// `[C, frames, h, w]`, when the manifest normalises outside the graphs.
    fn per_channel(&self, z: &mut [f32], frames: usize, f: impl Fn(f32, f32, f32) -> f32) {
        if let Some(n) = &self.norm {
            let per = frames * self.latent.height * self.latent.width;
            for (c, chunk) in z.chunks_exact_mut(per).enumerate() {
                let (m, s) = (n.mean[c], n.std[c]);
                chunk.iter_mut().for_each(|v| *v = f(*v, m, s));
            }
        }
    }

    fn normalise(&self, z: &mut [f32], frames: usize) {
        self.per_channel(z, frames, |v, m, s| (v - m) / s);
    }

    /// Source clip `[3, F, H, W]` in [−1, 1] → latents `[C, F', h, w]`.
    pub fn encode_clip(&mut self, clip: &[f32]) -> Result<Array4<f32>> {
        let mut z = self.encoder.run(&[clip])?;
        self.normalise(&mut z, self.latent.frames);
        Ok(Array4::from_shape_vec(self.latent.dims(), z).expect("checked by the manifest"))
    }

    /// One frame `[3, 1, H, W]` in [−1, 1] → its latent `[C, h, w]`.
    pub fn encode_first(&mut self, frame: &[f32]) -> Result<Array3<f32>> {
        let mut z = self.first.run(&[frame])?;
        self.normalise(&mut z, 1);
        let l = self.latent;
        Ok(Array3::from_shape_vec((l.channels, l.height, l.width), z)
            .expect("checked by the manifest"))
    }

    /// Latents `[C, F', h, w]` → clip `[3, F, H, W]` in [−1, 1].
    pub fn decode(&mut self, z: &Array4<f32>) -> Result<Vec<f32>> {
        if z.shape() != self.latent.dims() {
            return Err(GenerateError::Invalid(format!(
                "latents of shape {:?}, the decoder takes {:?}",
                z.shape(),
                self.latent.dims()
            )));
        }
        let mut flat: Vec<f32> = z.iter().copied().collect();
        self.per_channel(&mut flat, self.latent.frames, |v, m, s| v * s + m);
        self.decoder.run(&[&flat])
    }

    /// The model's pixel side.
    pub fn video(&self) -> VideoSpec {
        self.video
    }
}
