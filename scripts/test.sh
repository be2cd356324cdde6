#!/usr/bin/env bash
# The whole test suite: formatting, lints, Rust tests (optimised test profile), then the Python
# package: built and installed by pip (maturin, release) into a venv under target/, and its
# pytest suite run against it.
set -euo pipefail
cd "$(dirname "$0")/.."
cargo fmt --all -- --check
cargo clippy --workspace --all-targets -- -D warnings
cargo test --workspace

# The `lwl` binary the CLI-parity tests compare with, from the test profile's artefacts
# (--workspace --tests: the same feature set as `cargo test`, so nothing is rebuilt but the bin)
cargo build --workspace --profile test --bins --tests
py_env="${LWL_PY_ENV:-target/pyenv}"
if [ ! -x "$py_env/bin/python" ]; then
    python3 -m venv "$py_env"
fi
pip=("$py_env/bin/python" -m pip --disable-pip-version-check -q)
# pandas only lets scikit-learn run its DataFrame checks; it is no dependency of the package.
"${pip[@]}" install "./crates/lwl-py[test]" pandas
LWL_BIN="$PWD/target/debug/lwl" "$py_env/bin/python" -m pytest -q -p no:cacheprovider \
    crates/lwl-py/tests
