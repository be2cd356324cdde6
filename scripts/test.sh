#!/usr/bin/env bash
# The whole test suite: formatting, lints, Rust tests (optimised test profile).
set -euo pipefail
cd "$(dirname "$0")/.."
cargo fmt --all -- --check
cargo clippy --workspace --all-targets -- -D warnings
cargo test --workspace
