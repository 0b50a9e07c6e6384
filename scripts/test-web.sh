#!/usr/bin/env bash
# Browser tests of the site (CI entry point): installs what is missing
# (Debian's Chromium, wasm-bindgen-cli at the pinned version, the npm
# packages), runs the wasm-bindgen tests of the solver's bindings in Node
# (solver-wasm/tests/wasm_bindings.rs), builds www/dist and the native tools
# the tests run (the comparison tracker, the command line, the case generator
# tests/make_cases.rs), then runs the Playwright tests with node's test
# runner. Sample cases in ../shared/data/cases are used when present; without
# them the tests use proxies the project renders and encodes itself (cached
# in www/test-output/work), so every test runs in a clone.
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
cd "$root"
WASM_BINDGEN_VERSION=0.2.130
SUDO=""; [ "$(id -u)" -ne 0 ] && SUDO="sudo"

need_apt=()
command -v chromium >/dev/null || need_apt+=(chromium)
command -v ffmpeg >/dev/null || need_apt+=(ffmpeg)
command -v node >/dev/null || need_apt+=(nodejs npm)
if [ ${#need_apt[@]} -gt 0 ]; then
  echo "test-web: installing ${need_apt[*]}" >&2
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends "${need_apt[@]}" >/dev/null
fi

rustup target list --installed 2>/dev/null | grep -q wasm32-unknown-unknown || rustup target add wasm32-unknown-unknown

# The CLI must match the wasm-bindgen crate exactly; installing it is the
# slow step, so an installed one of the right version is kept. It also
# provides wasm-bindgen-test-runner.
if [ "$(wasm-bindgen --version 2>/dev/null | awk '{print $2}')" != "$WASM_BINDGEN_VERSION" ] \
  || [ "$(wasm-bindgen-test-runner --version 2>/dev/null | awk '{print $2}')" != "$WASM_BINDGEN_VERSION" ]; then
  echo "test-web: installing wasm-bindgen-cli $WASM_BINDGEN_VERSION" >&2
  # Not --locked: its lock file names a webpki-roots release the registry
  # mirror here does not carry.
  cargo install wasm-bindgen-cli --version "$WASM_BINDGEN_VERSION"
fi

# The bindings themselves (src/wasm.rs), compiled to wasm32 and run in Node
# by wasm-bindgen-test-runner: every export called with JS values, checked
# against the rendered truth and the native API.
echo "test-web: wasm-bindgen tests of the solver's bindings (Node)" >&2
CARGO_TARGET_WASM32_UNKNOWN_UNKNOWN_RUNNER=wasm-bindgen-test-runner \
  cargo test --release --target wasm32-unknown-unknown -p proxypose-solver --test wasm_bindings
# Again built with SIMD128, as the page's fast module is: its YUV kernel
# (src/yuv/kernel/simd128.rs) must give the same bytes. Its own target
# folder, so the two flag sets do not rebuild each other.
echo "test-web: the same tests built with SIMD128 (Node)" >&2
CARGO_TARGET_WASM32_UNKNOWN_UNKNOWN_RUNNER=wasm-bindgen-test-runner \
  CARGO_TARGET_WASM32_UNKNOWN_UNKNOWN_RUSTFLAGS="-C target-feature=+simd128" \
  CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$PWD/target}/wasm-simd128" \
  cargo test --release --target wasm32-unknown-unknown -p proxypose-solver --test wasm_bindings

[ -d www/node_modules/playwright-core ] || npm --prefix www ci --no-audit --no-fund

npm --prefix www run build
# The native tools the tests run, in one build (so the crates they share are
# compiled once): the comparison tracker, the command line (parity test), the
# case generator and the window proxies of the chaining test.
cargo build --release -p proxypose-web --example track_frames -p proxypose --bin proxypose --example chain_windows \
  -p proxypose-e2e --bin make_cases
npm --prefix www test
