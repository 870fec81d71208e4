#!/usr/bin/env bash
# Start-up and shutdown of a learner holding N idle experiments (no actors), run from the
# workspace root after `cargo build --release --workspace --bins`:
#   bash docs/shutdown-bench.sh 300
# Prints the time the N `ctl start` calls took (each a process of its own), the learner's
# threads, resident memory and CPU while idle, and how long SIGTERM took to end it.
set -euo pipefail
n=${1:-300}
learner=target/release/learner
data=$(mktemp -d)
export LTLZERO_TOKEN=shutdown-bench
"$learner" serve --listen 127.0.0.1:0 --data-dir "$data" --max-experiments $((n + 1)) >"$data/out" 2>"$data/log" &
pid=$!
trap 'kill -9 $pid 2>/dev/null || true; rm -rf "$data"' EXIT
until grep -q "listening on" "$data/out"; do sleep 0.1; done
url="http://$(sed -n 's/^listening on //p' "$data/out")"
began=$(date +%s.%N)
for _ in $(seq "$n"); do
  "$learner" ctl --learner "$url" start cases/sequential_delivery_0.toml --set slip=0.8 --set max_seconds=3600 >/dev/null
done
echo "$n starts: $(echo "$(date +%s.%N) - $began" | bc) s"
sleep 5
ticks() { awk '{print $14 + $15}' "/proc/$pid/stat"; }
before=$(ticks); sleep 10; after=$(ticks)
echo "idle: $(ls "/proc/$pid/task" | wc -l) threads, $(awk '/VmRSS/ {print $2 / 1024 " MiB"}' "/proc/$pid/status"), $(( (after - before) )) CPU ticks in 10 s ($(getconf CLK_TCK)/s)"
began=$(date +%s.%N)
kill -TERM $pid
wait $pid || true
echo "SIGTERM: $(echo "$(date +%s.%N) - $began" | bc) s"
