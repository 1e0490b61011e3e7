#!/bin/bash
# The Python examples against real programs: client/python/stream_frames.py streams frames to
# a shardmesh-server on 127.0.0.1 and reads the triangles back; client/python/write_cache.py
# writes a cache from numpy arrays that `shardmesh replay` then replays.
#   python_clients_test.sh SERVER_BIN CLI_BIN STUBS_DIR SOURCE_DIR
set -euo pipefail
server=$1 cli=$2 stubs=$3 src=$4
py=/usr/bin/python3
tmp=$(mktemp -d)
srv_pid=
cleanup() {
  if [ -n "$srv_pid" ]; then kill "$srv_pid" 2>/dev/null || true; wait "$srv_pid" 2>/dev/null || true; fi
  rm -rf "$tmp"
}
trap cleanup EXIT
fail() { echo "FAIL: $*" >&2; exit 1; }

# 1. stream_frames.py against a server process (port 0: it prints the port it got).
"$server" --listen 127.0.0.1:0 --threads 2 --log-level warn > "$tmp/port" &
srv_pid=$!
for _ in $(seq 100); do grep -q '^listening' "$tmp/port" 2>/dev/null && break; sleep 0.1; done
port=$(awk '/^listening/ {print $2}' "$tmp/port")
[ -n "$port" ] || fail "the server printed no port"
"$py" "$src/client/python/stream_frames.py" --server "127.0.0.1:$port" --stubs "$stubs" --frames 6 > "$tmp/stream.out"
cat "$tmp/stream.out"
[ "$(grep -c '^frame ' "$tmp/stream.out")" = 6 ] || fail "expected 6 frames back"
# Before the upper half moves: no fracture triangles, no breaks; at the end both.
grep -q '^frame 0: .* (0 fracture), 0 bonds broken' "$tmp/stream.out" || fail "frame 0 should be intact"
last=$(grep '^frame 5:' "$tmp/stream.out")
fracture=$(sed -E 's/.*\(([0-9]+) fracture\).*/\1/' <<< "$last")
broken=$(sed -E 's/.*, ([0-9]+) bonds broken/\1/' <<< "$last")
[ "$fracture" -gt 0 ] && [ "$broken" -gt 0 ] || fail "the last frame should have fracture triangles and breaks: $last"
kill "$srv_pid"; wait "$srv_pid" || fail "the server did not shut down cleanly"
srv_pid=

# 2. write_cache.py, then shardmesh replay of that cache.
"$py" "$src/client/python/write_cache.py" "$tmp/py.h5" --frames 6 --n 4
"$cli" replay "$tmp/py.h5" --in-process --out "$tmp/out" --format ply -q > "$tmp/replay.out" 2>&1 || { cat "$tmp/replay.out"; fail "replay failed"; }
cat "$tmp/replay.out"
grep -q 'replayed 6 frames' "$tmp/replay.out" || fail "replay did not replay 6 frames"
[ "$(ls "$tmp/out"/frame_*.ply | wc -l)" = 6 ] || fail "expected 6 PLY files"
broken=$(sed -nE 's/.*; ([0-9]+) bonds broken/\1/p' "$tmp/replay.out")
[ -n "$broken" ] && [ "$broken" -gt 0 ] || fail "the replayed cache should break bonds (its break_stretch attribute)"
echo "python clients: OK"
