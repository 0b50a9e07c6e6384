#!/usr/bin/env bash
# Installs ONNX Runtime 1.31.1 (PyPI's `onnxruntime` wheel, CPU) for proxypose's
# generator and prints the path of its shared library, for ORT_DYLIB_PATH:
#
#   export ORT_DYLIB_PATH="$(scripts/setup-ort.sh)"
#
# The wheel goes into pip's user site (`pip install --user`), or into the venv
# named by ORT_VENV if set (created if missing; keep it under an ignored path,
# e.g. ORT_VENV=.ort/venv). Idempotent: pip skips what is already installed.
# Progress goes to stderr, only the path to stdout.
set -euo pipefail

VERSION=1.31.1
PY=${PYTHON:-python3}

if [ -n "${ORT_VENV:-}" ]; then
  [ -x "$ORT_VENV/bin/python" ] || "$PY" -m venv "$ORT_VENV" >&2
  PY="$ORT_VENV/bin/python"
  "$PY" -m pip install -q "onnxruntime==$VERSION" >&2
else
  # --break-system-packages only matters where the system Python is marked
  # externally managed (Debian 12); a user install does not touch it.
  "$PY" -m pip install -q --user "onnxruntime==$VERSION" >&2 2>/dev/null ||
    "$PY" -m pip install -q --user --break-system-packages "onnxruntime==$VERSION" >&2
fi

# find_spec locates the package without importing it (no numpy needed).
lib=$("$PY" - "$VERSION" <<'PYEOF'
import importlib.util, os, sys
spec = importlib.util.find_spec("onnxruntime")
if spec is None or not spec.submodule_search_locations:
    sys.exit("setup-ort: onnxruntime is not importable after installing it")
path = os.path.join(list(spec.submodule_search_locations)[0], "capi",
                    "libonnxruntime.so." + sys.argv[1])
if not os.path.isfile(path):
    sys.exit("setup-ort: %s is missing from the installed wheel" % path)
print(path)
PYEOF
)
echo "$lib"
