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

use super::manifest::{DType, Manifest, TensorSpec, VELOCITY};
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

/// Where a graph runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Device {
    /// ONNX Runtime's CPU provider.
    #[default]
    Cpu,
    /// The CUDA provider (needs the `onnxruntime-gpu` library and a GPU);
    /// nodes it cannot run fall back to the CPU.
    Cuda,
}

impl Device {
    /// The command line's spelling.
    pub fn name(self) -> &'static str {
        match self {
            Device::Cpu => "cpu",
            Device::Cuda => "cuda",
        }
    }
}

/// How sessions are built.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct SessionOptions {
    /// Execution provider.
    pub device: Device,
    /// Intra-op threads, 0 for ONNX Runtime's choice.
    pub threads: usize,
}

/// One graph of the model folder in an ONNX Runtime session, with its
/// inputs and outputs checked against the manifest. Every input and output is
/// `float32` (the manifest refuses other types for now).
pub struct Graph {
    session: Session,
    path: PathBuf,
    inputs: Vec<TensorSpec>,
    outputs: Vec<TensorSpec>,
}

impl std::fmt::Debug for Graph {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Graph")
            .field("path", &self.path)
            .field("inputs", &self.inputs)
            .field("outputs", &self.outputs)
            .finish_non_exhaustive()
    }
}

impl Graph {
    /// Opens the graph `role` of `manifest` and checks that its inputs and
    /// outputs have the manifest's names, element types and shapes (a dynamic
    /// dimension in the graph matches any).
    pub fn open(
        runtime: &Runtime,
        manifest: &Manifest,
        role: &str,
        options: SessionOptions,
    ) -> Result<Self> {
        let spec = manifest
            .graphs
            .get(role)
            .ok_or_else(|| GenerateError::Manifest {
                path: manifest.path.clone(),
                msg: format!("graphs: no \"{role}\" graph"),
            })?;
        Self::from_file(
            runtime,
            &manifest.graph_path(spec),
            &spec.inputs,
            &spec.outputs,
            options,
        )
    }

    /// Opens the graph file at `path` and checks it against `inputs` and
    /// `outputs`, as [`Graph::open`] does with a manifest's entry (for graphs
    /// outside a model folder, such as a timing graph).
    pub fn from_file(
        runtime: &Runtime,
        path: &Path,
        inputs: &[TensorSpec],
        outputs: &[TensorSpec],
        options: SessionOptions,
    ) -> Result<Self> {
        let path = path.to_path_buf();
        let gerr = |msg: String| GenerateError::Graph {
            path: path.clone(),
            msg,
        };
        let mut builder = Session::builder(&runtime.env).map_err(|e| gerr(e.to_string()))?;
        if options.threads > 0 {
            builder = builder
                .with_intra_threads(options.threads)
                .map_err(|e| gerr(e.to_string()))?;
        }
        if options.device == Device::Cuda {
            builder = with_cuda(builder, runtime)?;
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
        check_io("input", inputs, &graph_inputs, true).map_err(&gerr)?;
        check_io("output", outputs, &graph_outputs, false).map_err(&gerr)?;
        if outputs.is_empty() {
            return Err(gerr("no output to read is named".into()));
        }
        Ok(Graph {
            session,
            path,
            inputs: inputs.to_vec(),
            outputs: outputs.to_vec(),
        })
    }

    /// The graph file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The manifest's inputs, in order.
    pub fn inputs(&self) -> &[TensorSpec] {
        &self.inputs
    }

    /// The manifest's outputs, in order.
    pub fn outputs(&self) -> &[TensorSpec] {
        &self.outputs
    }

    /// Runs the graph on one flat row-major buffer per manifest input, in the
    /// manifest's order, and returns the first output's values.
    pub fn run(&mut self, values: &[&[f32]]) -> Result<Vec<f32>> {
        if values.len() != self.inputs.len() {
            return Err(GenerateError::Invalid(format!(
                "{}: {} inputs given, the graph takes {}",
                self.path.display(),
                values.len(),
                self.inputs.len()
            )));
        }
        let mut feed = Vec::with_capacity(values.len());
        for (spec, data) in self.inputs.iter().zip(values) {
            if data.len() != spec.len() {
                return Err(GenerateError::Invalid(format!(
                    "{}: input \"{}\" needs {} values ({:?}), got {}",
                    self.path.display(),
                    spec.name,
                    spec.len(),
                    spec.shape,
                    data.len()
                )));
            }
            let shape: Vec<i64> = spec.shape.iter().map(|&d| d as i64).collect();
            let t = Tensor::from_array((shape, data.to_vec()))
                .map_err(|e| GenerateError::Model(format!("input \"{}\": {e}", spec.name)))?;
            feed.push((spec.name.clone(), t));
        }
        let outputs = self
            .session
            .run(feed)
            .map_err(|e| GenerateError::Model(format!("{}: {e}", self.path.display())))?;
        let out = &self.outputs[0];
        let value = outputs.get(&out.name).ok_or_else(|| {
            GenerateError::Model(format!(
                "{}: no output \"{}\"",
                self.path.display(),
                out.name
            ))
        })?;
        let (_, data) = value
            .try_extract_tensor::<f32>()
            .map_err(|e| GenerateError::Model(format!("output \"{}\": {e}", out.name)))?;
        if data.len() != out.len() {
            return Err(GenerateError::Model(format!(
                "{}: output \"{}\" has {} values, the manifest says {:?}",
                self.path.display(),
                out.name,
                data.len(),
                out.shape
            )));
        }
        Ok(data.to_vec())
    }
}

/// Adds the CUDA provider, refusing (rather than silently running on the CPU)
/// when the loaded library has none.
fn with_cuda(
    builder: ort::session::builder::SessionBuilder,
    runtime: &Runtime,
) -> Result<ort::session::builder::SessionBuilder> {
    use ort::ep::ExecutionProvider;
    let missing = || {
        GenerateError::Runtime(format!(
            "--device cuda: {} has no CUDA execution provider; install onnxruntime-gpu \
             (`pip install onnxruntime-gpu==1.31.1`) and point --ort-lib or {ORT_DYLIB_ENV} \
             at its onnxruntime/capi/libonnxruntime.so.1.31.1, or use --device cpu",
            runtime.library.display()
        ))
    };
    if !ort::ep::CUDA::is_available().unwrap_or(false) {
        return Err(missing());
    }
    builder
        .with_execution_providers([ort::ep::CUDA::default().build().error_on_failure()])
        .map_err(|e| GenerateError::Runtime(format!("--device cuda: {e}")))
}

/// The manifest's velocity graph as a [`Velocity`] model. The prompt
/// embedding, when the graph takes one, is fed with every call.
pub struct OnnxVelocity {
    graph: Graph,
    prompt: Option<Vec<f32>>,
    latent: [usize; 4],
}

impl std::fmt::Debug for OnnxVelocity {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("OnnxVelocity")
            .field("graph", &self.graph)
            .field("prompt", &self.prompt.as_ref().map(Vec::len))
            .finish_non_exhaustive()
    }
}

impl OnnxVelocity {
    /// Opens the velocity graph of `manifest` on the CPU with `threads`
    /// intra-op threads (0: ONNX Runtime's choice); see [`OnnxVelocity::open`].
    pub fn new(runtime: &Runtime, manifest: &Manifest, threads: usize) -> Result<Self> {
        Self::open(
            runtime,
            manifest,
            SessionOptions {
                device: Device::Cpu,
                threads,
            },
        )
    }

    /// Opens the velocity graph of `manifest` and, when it takes the prompt
    /// embedding, reads the manifest's prompt file.
    pub fn open(runtime: &Runtime, manifest: &Manifest, options: SessionOptions) -> Result<Self> {
        let graph = Graph::open(runtime, manifest, VELOCITY, options)?;
        let prompt = if graph.inputs().len() == 5 {
            Some(manifest.load_prompt()?)
        } else {
            None
        };
        Ok(OnnxVelocity {
            graph,
            prompt,
            latent: manifest.latent.dims(),
        })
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
        // Row-major views; a copy only for latents in another layout.
        let (xs, ys) = (x.as_standard_layout(), y.as_standard_layout());
        let (t, ft) = ([timestep], [first_timestep]);
        let mut values: Vec<&[f32]> = vec![
            xs.as_slice().expect("standard layout is contiguous"),
            ys.as_slice().expect("standard layout is contiguous"),
            &t,
            &ft,
        ];
        if let Some(p) = &self.prompt {
            values.push(p);
        }
        let data = self.graph.run(&values)?;
        Array4::from_shape_vec(self.latent, data).map_err(|_| {
            GenerateError::Model(format!(
                "{}: the velocity does not have the latent's {} elements",
                self.graph.path().display(),
                self.latent.iter().product::<usize>()
            ))
        })
    }
}
