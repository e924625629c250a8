#!/usr/bin/env bash
# Bounded fuzzing of every target, as CI runs it: builds the targets (cargo +nightly fuzz,
# no sanitizer: safe Rust, and the build keeps debug assertions and overflow checks), writes
# the seed corpora from the project's generators, then runs each target for SECONDS (default
# 25) from its corpus. A crash, timeout or out-of-memory fails the run, with the reproducing
# input left in fuzz/artifacts/<target>/.
# Env: CARGO_FUZZ_TARGET_DIR (build dir, default /var/tmp/dnaas-fuzz-target, outside the clone
# so runs reuse it).
set -euo pipefail
cd "$(dirname "$0")"
seconds="${1:-25}"
export CARGO_TARGET_DIR="${CARGO_FUZZ_TARGET_DIR:-/var/tmp/dnaas-fuzz-target}"

echo "== build the fuzz targets"
cargo +nightly fuzz build -s none
echo "== seed corpora"
cargo +nightly run --quiet --locked --release --features seeds --bin seeds -- corpus

bin="$CARGO_TARGET_DIR/x86_64-unknown-linux-gnu/release"
status=0
for t in mesh_load obj_parse stl_parse protocol_decode params_json; do
  case "$t" in
    obj_parse | stl_parse | mesh_load) max_len=65536 ;;
    *) max_len=16384 ;;
  esac
  mkdir -p "artifacts/$t" "corpus/$t"
  echo "== fuzz $t for ${seconds} s"
  if ! "$bin/$t" -max_total_time="$seconds" -rss_limit_mb=2048 -timeout=10 \
    -max_len="$max_len" -print_final_stats=1 -artifact_prefix="artifacts/$t/" \
    "corpus/$t" >"artifacts/$t.log" 2>&1; then
    echo "fuzz/run.sh: $t failed; reproduce with: $bin/$t artifacts/$t/<file>" >&2
    grep -E -A30 "panicked|ERROR: libFuzzer|SUMMARY" "artifacts/$t.log" | head -60 >&2 || true
    status=1
  fi
  grep -E "stat::number_of_executed_units|Done [0-9]+ runs" "artifacts/$t.log" || true
done
exit "$status"
