#!/usr/bin/env bash
# The whole test suite, on a fresh machine: Rust tests, then the Python flight tests against the
# real binaries. Installs the Python test dependencies into .venv (pip from PyPI).
set -euo pipefail
cd "$(dirname "$0")/.."

echo "== cargo test (workspace) =="
cargo test --workspace --all-targets --locked

echo "== build release binaries for the flight tests =="
cargo build --release --locked -p sitl -p autopilot -p missions

echo "== python test environment (.venv) =="
if [ ! -x .venv/bin/python ]; then
    python3 -m venv .venv
fi
.venv/bin/python -m pip install --quiet --disable-pip-version-check -r tests/requirements.txt

echo "== pytest =="
AIRBALL_BIN_DIR="$PWD/target/release" .venv/bin/python -m pytest -q tests "$@"
