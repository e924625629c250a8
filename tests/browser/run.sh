#!/usr/bin/env bash
# Browser tests of the web viewer against a real coordinator:
#   builds dnaas-coordinator, starts it (2 in-process workers, HTTP and Zenoh on free loopback
#   ports, a fresh sled dir), waits until it answers, runs `node --test tests/browser/`, and
#   stops it. Needs /usr/bin/chromium (Debian `chromium`) and `npm ci --prefix web`.
# Env: CARGO_TARGET_DIR (build dir), CHROMIUM (browser path), DNAAS_SHOTS (screenshot dir),
#      DNAAS_COORDINATOR (use this binary instead of building one).
set -euo pipefail
cd "$(dirname "$0")/../.."

if [[ ! -x "${CHROMIUM:-/usr/bin/chromium}" ]]; then
  echo "run.sh: ${CHROMIUM:-/usr/bin/chromium} is missing (apt-get install -y chromium)" >&2
  exit 2
fi
if [[ ! -d web/node_modules/playwright-core || ! -d web/node_modules/three ]]; then
  npm ci --prefix web --no-audit --no-fund
fi

target="${CARGO_TARGET_DIR:-$PWD/target}"
bin="${DNAAS_COORDINATOR:-}"
if [[ -z "$bin" ]]; then
  echo "== build dnaas-coordinator"
  cargo build --quiet --locked -p coordinator --bin dnaas-coordinator
  bin="$target/debug/dnaas-coordinator"
fi

free_port() {
  node -e "const s=require('net').createServer();s.listen(0,'127.0.0.1',()=>{console.log(s.address().port);s.close()})"
}
http_port="$(free_port)"
zenoh_port="$(free_port)"
while [[ "$zenoh_port" == "$http_port" ]]; do zenoh_port="$(free_port)"; done

work="$(mktemp -d -t dnaas-browser-XXXXXX)"
log="$work/coordinator.log"
pid=""
cleanup() {
  if [[ -n "$pid" ]] && kill -0 "$pid" 2>/dev/null; then
    kill "$pid" 2>/dev/null || true
    for _ in $(seq 50); do kill -0 "$pid" 2>/dev/null || break; sleep 0.1; done  # // ok: poll interval
    kill -9 "$pid" 2>/dev/null || true
  fi
  rm -rf "$work"
}
trap cleanup EXIT

# Run a private copy: a target dir shared with another checkout may relink the binary.
cp "$bin" "$work/dnaas-coordinator"
bin="$work/dnaas-coordinator"

echo "== start coordinator: http 127.0.0.1:$http_port, zenoh tcp/127.0.0.1:$zenoh_port, db $work/db"
"$bin" --workers 2 --http "127.0.0.1:$http_port" --listen "tcp/127.0.0.1:$zenoh_port" \
  --db "$work/db" >"$log" 2>&1 &
pid=$!

url="http://127.0.0.1:$http_port"
for i in $(seq 300); do
  if curl -fsS -o /dev/null "$url/api/v1/workers" 2>/dev/null; then break; fi
  if ! kill -0 "$pid" 2>/dev/null; then
    echo "run.sh: the coordinator exited early; its log:" >&2
    cat "$log" >&2
    exit 1
  fi
  if [[ "$i" == 300 ]]; then
    echo "run.sh: no answer from $url after 30 s; log:" >&2
    cat "$log" >&2
    exit 1
  fi
  sleep 0.1  # // ok: poll interval
done
echo "== coordinator answers at $url"

# The viewer is embedded at compile time: make sure this binary serves this checkout's files.
for f in web/static/*; do
  name="$(basename "$f")"
  path="/$name"
  [[ "$name" == index.html ]] && path="/"
  if ! curl -fsS "$url$path" | cmp -s - "$f"; then
    echo "run.sh: the coordinator serves a different $path than $f: a stale or foreign build" >&2
    echo "        (rebuild: cargo build -p coordinator; a CARGO_TARGET_DIR shared between checkouts can cause this)" >&2
    exit 1
  fi
done

status=0
DNAAS_URL="$url" node --test --test-concurrency=1 tests/browser/ || status=$?
if [[ "$status" != 0 ]]; then
  echo "== coordinator log (last 60 lines)" >&2
  tail -n 60 "$log" >&2
fi
exit "$status"
