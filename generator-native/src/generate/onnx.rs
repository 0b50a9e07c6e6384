//! A [`Velocity`] model that runs the manifest's velocity graph with ONNX
//! Runtime through `ort`.
//!
//! ONNX Runtime is loaded at run time (`ort`'s `load-dynamic`) from a shared
//! library the user names: `--ort-lib PATH` or `ORT_DYLIB_PATH`. PyPI's
//! `onnxruntime==1.31.1` wheel carries one (`onnxruntime/capi/libonnxruntime.so.1.31.1`);
//! `scripts/setup-ort.sh` installs it and prints the path. Nothing is downloaded.

use std::path::{Path, PathBuf};
use std::sync::Mutex;

use ndarray::Array4;
use ort::session::Session;
use ort::value::{Tensor, TensorElementType, ValueType};

use super::manifest::{DType, Manifest, TensorSpec};
use super::sampler::Velocity;
use super::{GenerateError, Result};

/// Environment variable naming the ONNX Runtime library (the name `ort` uses).
pub const ORT_DYLIB_ENV: &str = "ORT_DYLIB_PATH";

/// The library to load: `explicit` (`--ort-lib`) if given, else
/// `$ORT_DYLIB_PATH`; it must be an existing file.
pub fn library_path(explicit: Option<&Path>) -> Result<PathBuf> {
    let path = match explicit {
        Some(p) => p.to_path_buf(),
        None => match std::env::var_os(ORT_DYLIB_ENV) {
            Some(p) if !p.is_empty() => PathBuf::from(p),
            _ => {
                return Err(GenerateError::Runtime(format!(
                    "no library given: pass --ort-lib PATH or set {ORT_DYLIB_ENV} \
                     (e.g. onnxruntime/capi/libonnxruntime.so.1.31.1 from \
                     `pip install onnxruntime==1.31.1`; scripts/setup-ort.sh prints it)"
                )))
            }
        },
    };
    if !path.is_file() {
        return Err(GenerateError::Runtime(format!(
            "{}: no such file (the ONNX Runtime shared library, libonnxruntime.so.1.31.1)",
            path.display()
        )));
    }
    Ok(path)
}

/// A loaded ONNX Runtime: the library plus an environment sessions share.
#[derive(Clone)]
pub struct Runtime {
    env: ort::environment::Environment,
    library: PathBuf,
}

impl std::fmt::Debug for Runtime {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Runtime")
            .field("library", &self.library)
            .finish_non_exhaustive()
    }
}

// `ort` binds one library per process and silently keeps the first, and ONNX
// Runtime allows one environment per process: keep both here, so that a second
// `load` of the same file shares them and one of another file is an error
// rather than a surprise.
static LOADED: Mutex<Option<Runtime>> = Mutex::new(None);

impl Runtime {
    /// Loads the library at `path` (see [`library_path`]) and creates the
    /// environment, once per process: later calls with the same file return
    /// the same runtime, calls with another file fail.
    pub fn load(path: &Path) -> Result<Self> {
        let path = library_path(Some(path))?;
        let canonical = path.canonicalize().unwrap_or_else(|_| path.clone());
        let mut loaded = LOADED.lock().unwrap_or_else(|e| e.into_inner());
        if let Some(rt) = loaded.as_ref() {
            if rt.library != canonical {
                return Err(GenerateError::Runtime(format!(
                    "{} is already loaded in this process; cannot load {} as well",
                    rt.library.display(),
                    canonical.display()
                )));
            }
            return Ok(rt.clone());
        }
        let builder = ort::init_from(&canonical)
            .map_err(|e| GenerateError::Runtime(format!("{}: {e}", canonical.display())))?;
        let env = builder
            .with_name("proxypose")
            .build()
            .map_err(|e| GenerateError::Runtime(format!("cannot create an environment: {e}")))?;
        let rt = Runtime {
            env,
            library: canonical,
        };
        *loaded = Some(rt.clone());
        Ok(rt)
    }

    /// Loads the library from `--ort-lib` or `$ORT_DYLIB_PATH`.
    pub fn from_env(explicit: Option<&Path>) -> Result<Self> {
        Self::load(&library_path(explicit)?)
    }

    /// The library file loaded.
    pub fn library(&self) -> &Path {
        &self.library
    }
}

/// The manifest's velocity graph in an ONNX Runtime session.
pub struct OnnxVelocity {
    session: Session,
    path: PathBuf,
    inputs: [TensorSpec; 4],
    output: TensorSpec,
    latent: [usize; 4],
}

impl std::fmt::Debug for OnnxVelocity {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("OnnxVelocity")
            .field("path", &self.path)
            .field("inputs", &self.inputs)
            .field("output", &self.output)
            .finish_non_exhaustive()
    }
}

impl OnnxVelocity {
    /// Opens the velocity graph of `manifest` and checks that its inputs and
    /// output have the manifest's names, element types and shapes (a dynamic
    /// dimension in the graph matches any). `threads`: intra-op threads, 0 for
    /// ONNX Runtime's choice.
    pub fn new(runtime: &Runtime, manifest: &Manifest, threads: usize) -> Result<Self> {
        let spec = manifest.velocity();
        let path = manifest.graph_path(spec);
        let gerr = |msg: String| GenerateError::Graph {
            path: path.clone(),
            msg,
        };
        let mut builder = Session::builder(&runtime.env).map_err(|e| gerr(e.to_string()))?;
        if threads > 0 {
            builder = builder
                .with_intra_threads(threads)
                .map_err(|e| gerr(e.to_string()))?;
        }
        let session = builder
            .commit_from_file(&path)
            .map_err(|e| gerr(format!("cannot load: {e}")))?;
        let graph_inputs: Vec<(String, ValueType)> = session
            .inputs()
            .iter()
            .map(|o| (o.name().to_string(), o.dtype().clone()))
            .collect();
        let graph_outputs: Vec<(String, ValueType)> = session
            .outputs()
            .iter()
            .map(|o| (o.name().to_string(), o.dtype().clone()))
            .collect();
        check_io("input", &spec.inputs, &graph_inputs, true).map_err(&gerr)?;
        check_io("output", &spec.outputs, &graph_outputs, false).map_err(&gerr)?;
        let inputs = [0, 1, 2, 3].map(|i| spec.inputs[i].clone());
        Ok(OnnxVelocity {
            session,
            path,
            inputs,
            output: spec.outputs[0].clone(),
            latent: manifest.latent.dims(),
        })
    }

    fn tensor(spec: &TensorSpec, data: Vec<f32>) -> Result<Tensor<f32>> {
        let shape: Vec<i64> = spec.shape.iter().map(|&d| d as i64).collect();
        Tensor::from_array((shape, data))
            .map_err(|e| GenerateError::Model(format!("input \"{}\": {e}", spec.name)))
    }
}

fn element_type(d: DType) -> TensorElementType {
    match d {
        DType::Float32 => TensorElementType::Float32,
        DType::Float16 => TensorElementType::Float16,
        DType::Bfloat16 => TensorElementType::Bfloat16,
        DType::Int64 => TensorElementType::Int64,
    }
}

/// Checks manifest entries against a graph's inputs or outputs. Every entry
/// must exist with the same type and shape; for inputs, the graph may have no
/// others (they would have no value).
fn check_io(
    kind: &str,
    specs: &[TensorSpec],
    graph: &[(String, ValueType)],
    exhaustive: bool,
) -> std::result::Result<(), String> {
    let names = || {
        graph
            .iter()
            .map(|(n, t)| format!("\"{n}\" {t}"))
            .collect::<Vec<_>>()
            .join(", ")
    };
    for s in specs {
        let Some((_, ty)) = graph.iter().find(|(n, _)| *n == s.name) else {
            return Err(format!(
                "the manifest's {kind} \"{}\" is not in the graph, whose {kind}s are: {}",
                s.name,
                names()
            ));
        };
        let (Some(ety), Some(shape)) = (ty.tensor_type(), ty.tensor_shape()) else {
            return Err(format!("{kind} \"{}\" is {ty}, not a tensor", s.name));
        };
        if ety != element_type(s.dtype) {
            return Err(format!(
                "{kind} \"{}\" has element type {ety} in the graph, {} in the manifest",
                s.name,
                s.dtype.name()
            ));
        }
        let fits = shape.len() == s.shape.len()
            && shape
                .iter()
                .zip(&s.shape)
                .all(|(&g, &m)| g < 0 || g as usize == m);
        if !fits {
            return Err(format!(
                "{kind} \"{}\" has shape {:?} in the graph (-1: any), {:?} in the manifest",
                s.name,
                &shape[..],
                s.shape
            ));
        }
    }
    if exhaustive {
        if let Some((n, _)) = graph
            .iter()
            .find(|(n, _)| specs.iter().all(|s| s.name != *n))
        {
            return Err(format!(
                "the graph's {kind} \"{n}\" is not in the manifest, which lists: {}",
                specs
                    .iter()
                    .map(|s| format!("\"{}\"", s.name))
                    .collect::<Vec<_>>()
                    .join(", ")
            ));
        }
    }
    Ok(())
}

impl Velocity for OnnxVelocity {
    fn velocity(
        &mut self,
        x: &Array4<f32>,
        y: &Array4<f32>,
        timestep: f32,
        first_timestep: f32,
        _cond: bool,
    ) -> Result<Array4<f32>> {
        for (a, name) in [(x, "x"), (y, "y")] {
            if a.shape() != self.latent {
                return Err(GenerateError::Invalid(format!(
                    "{name} has shape {:?}, the manifest's latent is {:?}",
                    a.shape(),
                    self.latent
                )));
            }
        }
        // `iter` walks in logical row-major order whatever the memory layout.
        let values = [
            x.iter().copied().collect(),
            y.iter().copied().collect(),
            vec![timestep],
            vec![first_timestep],
        ];
        let mut feed = Vec::with_capacity(4);
        for (spec, data) in self.inputs.iter().zip(values) {
            feed.push((spec.name.clone(), Self::tensor(spec, data)?));
        }
        let [a, b, c, d] = <[_; 4]>::try_from(feed).expect("four inputs");
        let outputs = self
            .session
            .run(ort::inputs![a.0 => a.1, b.0 => b.1, c.0 => c.1, d.0 => d.1])
            .map_err(|e| GenerateError::Model(format!("{}: {e}", self.path.display())))?;
        let name = &self.output.name;
        let value = outputs.get(name).ok_or_else(|| {
            GenerateError::Model(format!("{}: no output \"{name}\"", self.path.display()))
        })?;
        let (_, data) = value
            .try_extract_tensor::<f32>()
            .map_err(|e| GenerateError::Model(format!("output \"{name}\": {e}")))?;
        Array4::from_shape_vec(self.latent, data.to_vec()).map_err(|_| {
            GenerateError::Model(format!(
                "output \"{name}\" has {} elements, the latent {}",
                data.len(),
                self.latent.iter().product::<usize>()
            ))
        })
    }
}
