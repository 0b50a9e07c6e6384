#!/usr/bin/env bash
# Installs what building and testing ProxyPose needs on Debian 12 (root or sudo).
# Idempotent: skips what is already there.
set -euo pipefail

need_apt=()
for pkg in ffmpeg libavcodec-dev libavformat-dev libavutil-dev libswscale-dev \
           libavfilter-dev libavdevice-dev clang libclang-dev pkg-config; do
  dpkg -s "$pkg" >/dev/null 2>&1 || need_apt+=("$pkg")
done
if [ ${#need_apt[@]} -gt 0 ]; then
  SUDO=""; [ "$(id -u)" -ne 0 ] && SUDO="sudo"
  echo "setup: installing ${need_apt[*]}" >&2
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends "${need_apt[@]}" >/dev/null
fi

if command -v rustup >/dev/null 2>&1; then
  rustup target list --installed | grep -q wasm32-unknown-unknown || rustup target add wasm32-unknown-unknown
fi

# A static FFmpeg of the system's version with only what the tools use, into
# .ffmpeg (a few minutes, once): Debian's shared libraries make every start of
# `proxypose` slow. SYSTEM_FFMPEG=1 keeps linking those.
if [ -z "${SYSTEM_FFMPEG:-}" ]; then
  "$(dirname "$0")/build-ffmpeg.sh"
fi
