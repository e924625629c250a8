#!/usr/bin/env bash
# The Python package's checks, as CI runs them: rustfmt and clippy on its native crate (its
# own cargo workspace), `pip install ./python` into a fresh venv (pip fetches the pinned
# maturin and numpy from PyPI and cargo builds the module in release), then its pytest suite
# against the workspace's dnaas and dnaas-coordinator binaries (built by
# `cargo test --workspace`; DNAAS_BIN_DIR overrides where they are).
set -euo pipefail
root="$(cd "$(dirname "$0")/../.." && pwd)"
cd "$root"
export DNAAS_BIN_DIR="${DNAAS_BIN_DIR:-${CARGO_TARGET_DIR:-$root/target}/debug}"
for b in dnaas dnaas-coordinator; do
  [[ -x "$DNAAS_BIN_DIR/$b" ]] || { echo "run.sh: $DNAAS_BIN_DIR/$b is not built (cargo test --workspace --no-run)" >&2; exit 1; }
done

echo "== python: rustfmt and clippy of the native crate"
cargo fmt --manifest-path python/Cargo.toml -- --check
cargo clippy --manifest-path python/Cargo.toml --locked --all-targets -- -D warnings

venv="$(mktemp -d -t dnaas-python-venv-XXXXXX)"
trap 'rm -rf "$venv"' EXIT
echo "== python: pip install ./python into a fresh venv ($venv)"
python3 -m venv "$venv"
"$venv/bin/pip" install --quiet --disable-pip-version-check ./python
"$venv/bin/pip" install --quiet --disable-pip-version-check -r python/tests/requirements.txt

echo "== python: pytest"
# Run from the repository root: the installed package is imported, not python/dnaas.
"$venv/bin/pytest" -q -p no:cacheprovider python/tests
