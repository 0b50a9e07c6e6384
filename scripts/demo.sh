#!/usr/bin/env bash
# The project's main job on a bundled example: sets up a fresh Debian machine,
# builds, tracks the example proxy video and scores it against its ground truth.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh
cargo run --release -p proxypose -- demo "$@"
