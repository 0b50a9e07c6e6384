#!/usr/bin/env bash
# Builds the static site into www/dist: both wasm packages (solver and
# viewer renderer), wasm-opt when Debian's binaryen is installed, the page's
# files and the demuxer. `npm --prefix www run build` calls this.
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
cd "$root"
target_dir="${CARGO_TARGET_DIR:-$root/target}"
www="$root/www"
pkg="$www/pkg"
dist="$www/dist"

command -v wasm-bindgen >/dev/null || { echo "build-web: wasm-bindgen not found (cargo install wasm-bindgen-cli --version 0.2.130)" >&2; exit 1; }
[ -d "$www/node_modules/mediabunny" ] || { echo "build-web: run 'npm --prefix www ci' first" >&2; exit 1; }

# Profiles for the browser, set here so the workspace's native profiles stay
# as they are: the solver optimised for speed, the renderer (mostly wgpu)
# for size; both with LTO, no unwinding machinery and no symbol names.
wasm_profiles=(
  --config 'profile.wasm-fast.inherits="release"' --config 'profile.wasm-fast.lto=true'
  --config 'profile.wasm-fast.codegen-units=1' --config 'profile.wasm-fast.panic="abort"'
  --config 'profile.wasm-small.inherits="release"' --config 'profile.wasm-small.lto=true'
  --config 'profile.wasm-small.codegen-units=1' --config 'profile.wasm-small.panic="abort"'
  --config 'profile.wasm-small.opt-level="z"'
  --config 'profile.wasm-fast.strip=true' --config 'profile.wasm-small.strip=true'
  --config 'profile.wasm-compat.inherits="wasm-fast"'
)
build() { # crate profile [extra cargo arguments]
  cargo build "${wasm_profiles[@]}" --profile "$2" --target wasm32-unknown-unknown -p "$1" "${@:3}"
}
# 128-bit SIMD lets LLVM vectorise the detector's pixel loops; the worker
# loads the build without it (wasm-compat, its own profile so the two never
# rebuild each other) where the browser cannot validate SIMD code.
build proxypose-solver wasm-fast --config 'target.wasm32-unknown-unknown.rustflags=["-C","target-feature=+simd128"]'
build proxypose-solver wasm-compat
build proxypose-web wasm-small

rm -rf "$pkg"
mkdir -p "$pkg"
wasm-bindgen --target web --no-typescript --out-dir "$pkg" \
  "$target_dir/wasm32-unknown-unknown/wasm-fast/proxypose_solver.wasm"
wasm-bindgen --target web --no-typescript --out-dir "$pkg" \
  "$target_dir/wasm32-unknown-unknown/wasm-small/proxypose_web.wasm"
# The fallback module shares the SIMD one's JavaScript glue (the same
# exports and imports), so only its .wasm is kept; a glue that differs would
# pair the worker's bindings with the wrong module, so it stops the build.
compat="$(mktemp -d)"
trap 'rm -rf "$compat"' EXIT
wasm-bindgen --target web --no-typescript --out-dir "$compat" \
  "$target_dir/wasm32-unknown-unknown/wasm-compat/proxypose_solver.wasm"
cmp -s "$compat/proxypose_solver.js" "$pkg/proxypose_solver.js" \
  || { echo "build-web: the solver's SIMD and fallback builds have different glue" >&2; exit 1; }
mv "$compat/proxypose_solver_bg.wasm" "$pkg/proxypose_solver_compat_bg.wasm"

# wasm-opt (binaryen) is optional. Versions before 117 mistype the externref
# table that wasm-bindgen's glue fills at start-up (both modules then fail to
# instantiate), so older ones, like Debian 12's 108, are skipped.
opt_version=$(wasm-opt --version 2>/dev/null | grep -o '[0-9]\+' | head -1 || true)
if [ -z "${NO_WASM_OPT:-}" ] && [ -n "$opt_version" ] && [ "$opt_version" -ge 117 ]; then
  opt() { # file level
    if wasm-opt "$2" --enable-bulk-memory --enable-sign-ext --enable-mutable-globals \
        --enable-nontrapping-float-to-int --enable-reference-types --enable-multivalue \
        "$1" -o "$1.opt"; then mv "$1.opt" "$1"; else
      rm -f "$1.opt"; echo "build-web: wasm-opt could not process $(basename "$1"); kept as is" >&2; fi
  }
  opt "$pkg/proxypose_solver_bg.wasm" -O3 --enable-simd
  opt "$pkg/proxypose_solver_compat_bg.wasm" -O3
  opt "$pkg/proxypose_web_bg.wasm" -Oz
elif [ -n "$opt_version" ]; then
  echo "build-web: wasm-opt $opt_version is too old (needs 117+), skipped" >&2
fi

rm -rf "$dist"
mkdir -p "$dist/vendor"
cp -r "$www/src/." "$dist/"
cp -r "$pkg" "$dist/pkg"
cp "$www/node_modules/mediabunny/dist/bundles/mediabunny.min.mjs" "$dist/vendor/mediabunny.mjs"
cp "$www/node_modules/mediabunny/LICENSE" "$dist/vendor/mediabunny.LICENSE"

# The service worker's precache list: every file of the site (the example
# video too, 41 KB: the worker warms up on it, offline as well), under a
# version that changes with the content.
(
  cd "$dist"
  files=$(find . -type f ! -name sw.js | sort)
  version=$(cat $files | sha256sum | cut -c1-12)
  list=$(printf '%s\n' ./ $files | sed 's|^\./||; s|^$|./|' | awk 'BEGIN{printf "["} {printf "%s\"%s\"", (NR>1?", ":""), ($0==""?"./":$0)} END{printf "]"}')
  sed -i "s|__VERSION__|$version|; s|__FILES__|$list|" sw.js
)

for f in "$dist"/pkg/*.wasm; do
  printf 'build-web: %-28s %8d bytes (%d gzip)\n' "$(basename "$f")" "$(stat -c %s "$f")" "$(gzip -9c "$f" | wc -c)"
done
echo "build-web: site in $dist"
