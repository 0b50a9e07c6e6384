#!/usr/bin/env bash
# The project's test command: sets up a fresh Debian machine (apt packages, the
# wasm32 target, ONNX Runtime from PyPI's wheel for the generator's tests), then
# runs every test of the workspace, the browser tests, the Python package's
# tests and the Slurm test. Tests that need ../shared (sample cases)
# say so and skip when it is absent.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh
if [ -z "${ORT_DYLIB_PATH:-}" ]; then
  ORT_DYLIB_PATH="$(ORT_VENV="${ORT_VENV:-$PWD/.ort/venv}" scripts/setup-ort.sh)"
  export ORT_DYLIB_PATH
fi
echo "test: ONNX Runtime at $ORT_DYLIB_PATH" >&2
cargo test --workspace --release "$@"
# The browser viewer: wasm build, headless Chromium, Playwright (SKIP_WEB=1 skips).
if [ -z "${SKIP_WEB:-}" ]; then
  scripts/test-web.sh
fi
# The Python package: a venv in .py/venv, the extension built with maturin,
# pytest against the command line (SKIP_PYTHON=1 skips).
if [ -z "${SKIP_PYTHON:-}" ]; then
  scripts/test-python.sh
fi
# proxypose batch as Slurm array jobs on a one-node cluster of this machine
# (installs slurm-wlm and munge; SKIP_SLURM=1 skips).
if [ -z "${SKIP_SLURM:-}" ]; then
  scripts/test-slurm.sh
fi
