#!/usr/bin/env bash
# Installs vcs with its test tools and runs every check: Rust format, lints and tests, the
# type stubs against the built extension, Python lint and types, and the pytest suite.
#
# Works on a fresh machine with Python >= 3.11 and a Rust toolchain. Dependencies that are
# already satisfied (torch is a large download) are not reinstalled.
set -euo pipefail
cd "$(dirname "$0")/.."

echo "== install (pip builds the Rust core with maturin, release mode)"
python3 -m pip install --disable-pip-version-check --upgrade-strategy only-if-needed ".[test]"

echo "== cargo fmt / clippy / test"
cargo fmt --check
cargo clippy --all-targets -- -D warnings
cargo test

echo "== stubs and lint"
# Run from outside the checkout so that the installed package, not python/, is imported.
(cd /tmp && python3 -m mypy.stubtest vcs._core)
ruff check python tests benches
ruff format --check python tests benches
python3 -m mypy

echo "== pytest"
python3 -m pytest -q "$@"
