#!/usr/bin/env bash
# Creates the Python virtual environment for scripts/bench_pypots.py: PyPOTS
# (its GRU-D is the reference implementation we time ours against), PyTorch and
# h5py, all from PyPI.
#
# Usage: scripts/bench_pypots_setup.sh [VENV_DIR]     (default: .venv-bench)
#
# Why torch comes with the CUDA libraries: PyPI carries no CPU-only build of
# torch for Linux x86_64 (the +cpu wheels live only on the PyTorch index, which
# is not reachable here), and the PyPI wheel's libtorch*.so are dynamically
# linked against libcudart, libcublas, libcudnn, libnccl, ... .  Installing
# torch with --no-deps was tried: `import torch` then fails with
# "libcudart.so.13: cannot open shared object file", even on a machine without
# a GPU.  So the nvidia-* wheels (a few GB) are unavoidable; the benchmark runs
# torch on the CPU all the same.  --no-cache-dir keeps pip from holding a
# second copy of those GB in ~/.cache/pip.
#
# Pinned versions are the ones this script was verified with; override with
# TORCH_SPEC / PYPOTS_SPEC in the environment, e.g. TORCH_SPEC='torch==2.6.0'.
set -euo pipefail

VENV_DIR="${1:-.venv-bench}"
TORCH_SPEC="${TORCH_SPEC:-torch==2.15.0}"
PYPOTS_SPEC="${PYPOTS_SPEC:-pypots==1.5}"
PYTHON="${PYTHON:-python3}"

start=$(date +%s)
if [ ! -x "$VENV_DIR/bin/python" ]; then
    "$PYTHON" -m venv "$VENV_DIR"
fi
# Keep the venv out of git without editing the repository's .gitignore
# (python >= 3.13 does the same by itself).
[ -f "$VENV_DIR/.gitignore" ] || echo '*' > "$VENV_DIR/.gitignore"

PIP=("$VENV_DIR/bin/python" -m pip --disable-pip-version-check --no-cache-dir)
"${PIP[@]}" install --quiet --upgrade pip
"${PIP[@]}" install --quiet "$TORCH_SPEC" "$PYPOTS_SPEC" h5py

# Prove the environment imports and that torch computes on the CPU.
"$VENV_DIR/bin/python" - <<'PY'
import torch, pypots, h5py
from pypots.classification import GRUD  # noqa: F401  (the class the bench uses)
a = torch.randn(64, 64)
assert torch.isfinite(a @ a).all()
print(f"ok: torch {torch.__version__} (cuda available: {torch.cuda.is_available()}), "
      f"pypots {pypots.__version__}, h5py {h5py.__version__}")
PY
echo "venv: $VENV_DIR, $(du -sh "$VENV_DIR" | cut -f1), set up in $(( $(date +%s) - start )) s"
