#!/usr/bin/env bash
# The project's test command: sets up a fresh Debian machine, then runs every
# test of the workspace. Tests that need ../shared (sample cases) say so and
# skip when it is absent.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh
cargo test --workspace --release "$@"
