//! `proxypose-web`: the viewer's 3D trajectory view, drawn with wgpu (WebGPU
//! where the browser offers an adapter, WebGL2 otherwise).
//!
//! The crate does not link the solver: the page hands it the track's poses
//! and the cube's numbering and palette (which it gets from the solver's own
//! wasm package), so the two wasm files stay independent and small.

pub mod scene;
#[cfg(target_arch = "wasm32")]
mod view;

#[cfg(target_arch = "wasm32")]
pub use view::TrajectoryView;
