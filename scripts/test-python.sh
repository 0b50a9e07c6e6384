#!/usr/bin/env bash
# The Python package's tests: a venv under .py/venv (PY_VENV overrides) with
# maturin, numpy, pytest and evo from PyPI, the package built from
# generator-native/python (release, in the workspace's target/, so the
# crates it shares with the command line are not built twice), and pytest
# over generator-native/python/tests, which compare it with the `proxypose`
# binary built here. Arguments go to pytest.
set -euo pipefail
cd "$(dirname "$0")/.."
start=$(date +%s)
VENV="${PY_VENV:-$PWD/.py/venv}"
if [ ! -x "$VENV/bin/python" ]; then
  python3 -m venv "$VENV"
fi
PY="$VENV/bin/python"
# evo: the trajectory tool whose reading of the TUM file is tested.
"$PY" -m pip install -q --disable-pip-version-check "maturin>=1.9.4,<2" numpy pytest evo
# No build isolation: maturin is in the venv already, so pip does not fetch
# it again; --force-reinstall: a local folder's version does not change
# when its code does. maturin builds in release in the workspace's target/.
PATH="$VENV/bin:$PATH" "$PY" -m pip install -q --disable-pip-version-check --no-build-isolation --no-deps \
  --force-reinstall ./generator-native/python
# The command line the tests compare the package with, built with the
# extension's package selected too: then every crate resolves the same
# features as in maturin's build, so the solver and the CLI's library are
# reused from it (built alone, both would be compiled again, ~2 min).
cargo build --release -p proxypose -p proxypose-python --bin proxypose
echo "test-python: package built and installed in $(( $(date +%s) - start )) s" >&2
PATH="$VENV/bin:$PATH" PROXYPOSE_BIN="$PWD/target/release/proxypose" \
  "$PY" -m pytest -q generator-native/python/tests "$@"
echo "test-python: done in $(( $(date +%s) - start )) s" >&2
