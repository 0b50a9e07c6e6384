#!/usr/bin/env bash
# Per-stage solve times of the same 49 frames natively and in wasm (Node, and
# headless Chromium where it is installed),
# the wasm built as the page's two solver modules are (build-web.sh's
# wasm-fast profile, with and without SIMD): solver-wasm/examples/stage_times.rs.
# Equal pose hashes in the three runs mean the same track bit for bit.
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
cd "$root"
target_dir="${CARGO_TARGET_DIR:-$root/target}"
profile=(
  --config 'profile.wasm-fast.inherits="release"' --config 'profile.wasm-fast.lto=true'
  --config 'profile.wasm-fast.codegen-units=1' --config 'profile.wasm-fast.panic="abort"'
  --config 'profile.wasm-fast.strip=true' --config 'profile.wasm-compat.inherits="wasm-fast"'
)
build() { # profile [extra cargo arguments]
  cargo build -q "${profile[@]}" --profile "$1" --target wasm32-unknown-unknown -p proxypose-solver --example stage_times "${@:2}"
}
cargo build -q --release -p proxypose-solver --example stage_times
build wasm-fast --config 'target.wasm32-unknown-unknown.rustflags=["-C","target-feature=+simd128"]'
build wasm-compat
echo "== native"
"$target_dir/release/examples/stage_times"
echo "== wasm, SIMD (Node $(node --version))"
node scripts/stage-times.mjs "$target_dir/wasm32-unknown-unknown/wasm-fast/examples/stage_times.wasm"
echo "== wasm, no SIMD"
node scripts/stage-times.mjs "$target_dir/wasm32-unknown-unknown/wasm-compat/examples/stage_times.wasm"
# The page's engine, where Chromium and the page's npm packages are here.
if [[ -x "${CHROMIUM:-/usr/bin/chromium}" && -d www/node_modules/playwright-core ]]; then
  echo "== wasm, SIMD, in Chromium"
  node scripts/stage-times.mjs --chromium "$target_dir/wasm32-unknown-unknown/wasm-fast/examples/stage_times.wasm"
fi
