//! Times a stack of Wan-14B-sized DiT blocks through ONNX Runtime, to
//! estimate seconds per sampling step of the real model without its 28 GB
//! of weights. The graph comes from `export/make_timing_graph.py`
//! (`benches/fixtures/dit_blocks_14b.onnx`: 2 blocks, float16, weights made
//! by the graph).
//!
//! ```sh
//! ORT_DYLIB_PATH=.../onnxruntime/capi/libonnxruntime.so.1.31.1 \
//!   cargo run --release -p proxypose --example dit_timing -- \
//!   --graph generator-native/benches/fixtures/dit_blocks_14b.onnx --blocks 2 \
//!   --tokens 26624 --device cuda --runs 5
//! ```
//!
//! Prints the session load time, each run, the median per block, and the
//! estimate for the real model: 40 blocks, two guidance branches a step, 50
//! steps (the paper: 5.5 minutes for 50 steps on one H100). `--tokens 26624`
//! is 2 × 13 latent frames × 32 × 32 patches (512 × 512, 49 frames).

use std::path::PathBuf;
use std::time::Instant;

use proxypose::generate::manifest::{DType, TensorSpec};
use proxypose::generate::onnx::{Device, Graph, Runtime, SessionOptions};

struct Args {
    graph: PathBuf,
    blocks: usize,
    tokens: usize,
    text: usize,
    dim: usize,
    device: Device,
    runs: usize,
}

fn parse() -> Result<Args, String> {
    let mut a = Args {
        graph: PathBuf::from("generator-native/benches/fixtures/dit_blocks_14b.onnx"),
        blocks: 2,
        tokens: 26624,
        text: 512,
        dim: 5120,
        device: Device::Cpu,
        runs: 5,
    };
    let mut it = std::env::args().skip(1);
    while let Some(flag) = it.next() {
        let mut value = || it.next().ok_or(format!("{flag} needs a value"));
        let num = |v: String| v.parse::<usize>().map_err(|_| format!("{flag}: {v:?}"));
        match flag.as_str() {
            "--graph" => a.graph = PathBuf::from(value()?),
            "--blocks" => a.blocks = num(value()?)?,
            "--tokens" => a.tokens = num(value()?)?,
            "--text" => a.text = num(value()?)?,
            "--dim" => a.dim = num(value()?)?,
            "--runs" => a.runs = num(value()?)?.max(1),
            "--device" => {
                a.device = match value()?.as_str() {
                    "cpu" => Device::Cpu,
                    "cuda" => Device::Cuda,
                    d => return Err(format!("--device {d}: cpu or cuda")),
                }
            }
            _ => return Err(format!("unknown argument {flag}")),
        }
    }
    Ok(a)
}

fn main() {
    let a = match parse() {
        Ok(a) => a,
        Err(e) => {
            eprintln!("dit_timing: {e}");
            std::process::exit(2);
        }
    };
    let spec = |name: &str, shape: Vec<usize>| TensorSpec {
        name: name.into(),
        shape,
        dtype: DType::Float32,
    };
    let inputs = [
        spec("tokens", vec![1, a.tokens, a.dim]),
        spec("context", vec![1, a.text, a.dim]),
    ];
    let outputs = [spec("out", vec![1, a.tokens, a.dim])];
    let run = || -> proxypose::generate::Result<()> {
        let rt = Runtime::from_env(None)?;
        let t0 = Instant::now();
        let mut g = Graph::from_file(
            &rt,
            &a.graph,
            &inputs,
            &outputs,
            SessionOptions {
                device: a.device,
                threads: 0,
            },
        )?;
        println!(
            "{}: loaded in {:.1} s ({}, {} tokens, {} prompt tokens, width {})",
            a.graph.display(),
            t0.elapsed().as_secs_f64(),
            a.device.name(),
            a.tokens,
            a.text,
            a.dim
        );
        // Deterministic inputs of unit scale.
        let tokens: Vec<f32> = (0..a.tokens * a.dim)
            .map(|i| ((i as f32) * 0.618_034).sin())
            .collect();
        let context: Vec<f32> = (0..a.text * a.dim)
            .map(|i| ((i as f32) * 0.414_214).cos())
            .collect();
        let mut times = Vec::new();
        for r in 0..=a.runs {
            let t = Instant::now();
            let out = g.run(&[&tokens, &context])?;
            let s = t.elapsed().as_secs_f64();
            let finite = out.iter().all(|v| v.is_finite());
            println!(
                "  run {r}{}: {:.3} s{}",
                if r == 0 { " (warm-up)" } else { "" },
                s,
                if finite { "" } else { " (non-finite output!)" }
            );
            if r > 0 {
                times.push(s);
            }
        }
        times.sort_by(f64::total_cmp);
        let median = times[times.len() / 2];
        let per_block = median / a.blocks as f64;
        let step = per_block * 40.0 * 2.0;
        println!(
            "median {median:.3} s for {} blocks: {:.1} ms per block; Wan-14B estimate: \
             {step:.2} s per step (40 blocks, 2 guidance branches), {:.1} min for 50 steps \
             (paper: 5.5 min on one H100)",
            a.blocks,
            per_block * 1e3,
            step * 50.0 / 60.0
        );
        Ok(())
    };
    if let Err(e) = run() {
        eprintln!("dit_timing: {e}");
        std::process::exit(1);
    }
}
