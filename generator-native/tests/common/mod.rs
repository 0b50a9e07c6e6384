//! Helpers shared by the integration tests that need ONNX Runtime.

use std::path::{Path, PathBuf};

use proxypose::generate::onnx::ORT_DYLIB_ENV;

const LIB: &str = "libonnxruntime.so.1.31.1";

/// The ONNX Runtime library: `$ORT_DYLIB_PATH`, or `.ort/onnxruntime/capi/`
/// or the venv `.ort/venv` in the workspace, or pip's user site
/// (`scripts/setup-ort.sh` puts it in one of these). `None` (with a line
/// saying so) when there is none: the caller skips.
pub fn ort_lib() -> Option<PathBuf> {
    if let Some(p) = std::env::var_os(ORT_DYLIB_ENV).filter(|p| !p.is_empty()) {
        return Some(PathBuf::from(p));
    }
    let workspace = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let mut candidates = vec![workspace.join(".ort/onnxruntime/capi").join(LIB)];
    let mut libs = vec![workspace.join(".ort/venv/lib")];
    if let Some(home) = std::env::var_os("HOME") {
        libs.push(Path::new(&home).join(".local/lib"));
    }
    for lib in libs {
        if let Ok(dirs) = std::fs::read_dir(&lib) {
            for d in dirs.flatten() {
                candidates.push(d.path().join("site-packages/onnxruntime/capi").join(LIB));
            }
        }
    }
    let found = candidates.into_iter().find(|p| p.is_file());
    if found.is_none() {
        println!("skipped: ONNX Runtime library not found (set {ORT_DYLIB_ENV})");
    }
    found
}

/// The checked-in fixtures folder.
pub fn fixtures() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures")
}
