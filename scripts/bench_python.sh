#!/usr/bin/env bash
# The Python path against the CLI on release builds (scripts/bench_python.py says what is
# timed). Makes .venv-bench-python/ with the extension built by `maturin develop --release`.
# Usage: scripts/bench_python.sh [REPS]      (PHYSIONET_DIR set: predict on all of set-a)
# `maturin develop` installs editable: the extension lands in python/odegrud/, shared by
# every such venv, so this rebuilds it in release first (and scripts/python_tests.sh in debug).
set -euo pipefail
cd "$(dirname "$0")/.."
VENV=.venv-bench-python
[ -x "$VENV/bin/python" ] || python3 -m venv "$VENV"
"$VENV/bin/pip" install --quiet --disable-pip-version-check "maturin>=1.9,<2" patchelf numpy pandas tqdm
export VIRTUAL_ENV="$PWD/$VENV" PATH="$PWD/$VENV/bin:$PATH"
cargo build --quiet --release --bin odegrud
maturin develop --quiet --release --manifest-path python/Cargo.toml
ODEGRUD_BIN="$PWD/target/release/odegrud" python scripts/bench_python.py "$@"
