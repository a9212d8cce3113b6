#!/usr/bin/env bash
# The Python package's tests (python/tests/): a venv in .venv-python/ (made on first use),
# the extension built by maturin in the debug profile (it shares target/ with `cargo test`,
# so after that it links, not recompiles; patchelf lets maturin set the library's rpath),
# the CLI it is compared with, then pytest.
#
# Usage: scripts/python_tests.sh [pytest args]      e.g. scripts/python_tests.sh -k interrupt
# Needs PHYSIONET_DIR (or ../shared/data/physionet2012) for the set-a slice.
set -euo pipefail
cd "$(dirname "$0")/.."
VENV=${VENV:-.venv-python}
if [ ! -x "$VENV/bin/python" ]; then
  python3 -m venv "$VENV"
fi
VENV=$(cd "$VENV" && pwd)
"$VENV/bin/pip" install --quiet --disable-pip-version-check "maturin>=1.9,<2" patchelf numpy pandas pytest tqdm matplotlib pyarrow meds-evaluation meds-testing-helpers pyyaml
export VIRTUAL_ENV="$VENV" PATH="$VENV/bin:$PATH"
cargo build --quiet --bin odegrud
maturin develop --quiet --manifest-path python/Cargo.toml
export ODEGRUD_BIN="$PWD/target/debug/odegrud"
python -m pytest python/tests -q "$@"
