#!/usr/bin/env bash
# Byte-identity check for refactors (issue 12): simulates one log of every built-in scenario,
# processes it (forward and --smooth, with reports), processes data/sample.mcap, the golden
# fixture and the real drive (with and without --smooth), and prints one sha256 line per file.
#
#   scripts/identity.sh > /tmp/now.sha256 && diff scripts/identity.sha256 /tmp/now.sha256
#
# scripts/identity.sha256 holds the hashes recorded before the architecture change, plus those
# of the multirotor, fixed-wing and walker scenarios; with issue 13 the software DG's outputs
# (the real drive and every IMU scenario) were recorded again, the DG logs' lines unchanged;
# so again when the strapdown model's azimuth coupling took only the true specific force; the
# --smooth reports again when they gained smoother_temp_file_bytes (every .mcap unchanged).
# With issue 16 every output .mcap again (every report and simulated log unchanged): the poses'
# origin is the log's first fix with --smooth too, /dgkf/tf was added, and the provenance (the
# dgkf metadata's input_sha256, input_bytes and command_line; config.toml and report.json
# attachments); and again (reports and simulated logs unchanged) when dgkf.Heading gained its
# ±σ edges, dgkf.Innovation the gate's threshold, and /dgkf/log the run's summary line.
# With issue 17 the software DG's outputs and reports again (the GNSS noise matched to the
# innovations, the gate on for IMU logs); every DG log's line unchanged.
# And again the outputs with GNSS gaps (the real drive, bad-gnss): coast epochs at the GNSS
# records' interval after the first (dgkf_core::epoch::CoastClock); every other line unchanged.
# And again the real drive's outputs and reports (the gate's look-ahead, `[imu]
# gate_look_ahead`, uses 10 of its 19 rejected records late); every other line unchanged.
# With issue 30 (before its refactor, at 4e51802) the batch lines: `batch --junit --html` over the
# sample and two simulated logs, and shards 0/2, 1/2 joined by `batch merge`.
# Paths inside the outputs are relative (the script runs from a fixed temporary directory name),
# so the hashes do not depend on where the checkout is.
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
shared="$root/../shared"
cargo build --release --quiet --manifest-path "$root/Cargo.toml"
bin="${CARGO_TARGET_DIR:-$root/target}/release/dgkf"
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
cd "$work"
cp "$root/data/sample.mcap" sample.mcap
cp "$root/tests/data/golden_control.mcap" golden.mcap
cp "$root/tests/data/golden.toml" golden.toml
ln -s "$shared/data/drive_0708.mcap" drive.mcap

run() { # name, args...: process and record the outputs (or the error line)
  local name="$1"
  shift
  if ! "$bin" process "$@" -o "$name.out.mcap" --report "$name.report.json" 2>"$name.err"; then
    echo "error: $(cat "$name.err")" >"$name.out.mcap"
    : >"$name.report.json"
  fi
}

scenarios=$({ "$bin" simulate --scenario "?" -o x.mcap 2>&1 || true; } | sed -n 's/.*built-in (\(.*\)) nor.*/\1/p' | tr -d ',')
for s in $scenarios; do
  "$bin" simulate --scenario "$s" --seed 1 -o "sim-$s.mcap" 2>/dev/null
  run "sim-$s" "sim-$s.mcap"
  run "sim-$s.smooth" "sim-$s.mcap" --smooth
done
run sample sample.mcap
run sample.smooth sample.mcap --smooth
run golden golden.mcap --config golden.toml --smooth
run drive drive.mcap
run drive.smooth drive.mcap --smooth
run drive.outage drive.mcap --smooth --gnss-outage 150:20
# dgkf batch (issue 30): the sample and two simulated logs with --junit --html, and the same
# as shards 0/2 and 1/2 joined by `batch merge`.
mkdir -p batch-in
cp sample.mcap sim-paper-basic.mcap sim-multirotor.mcap batch-in/
batch() { # name, args...: a batch into batch-NAME/, its summary and JUnit beside it
  local name="$1"
  shift
  "$bin" batch batch-in --out-dir "batch-$name" --jobs 2 --junit "batch-$name.junit.xml" \
    --summary "batch-$name.summary.json" "$@" 2>"batch-$name.err" || true
}
batch all --html
batch shard0 --html --shard 0/2
batch shard1 --html --shard 1/2
"$bin" batch merge batch-shard0.summary.json batch-shard1.summary.json \
  --summary batch-merged.summary.json --junit batch-merged.junit.xml 2>batch-merged.err || true
# peak_rss_kb and wall_time_s are the fields of a report or summary that differ between
# identical runs, and JUnit's time attributes.
find . -name '*.json' -exec sed -i -E 's/"peak_rss_kb": *[0-9]+/"peak_rss_kb":0/; s/"wall_time_s": *[0-9.eE+-]+/"wall_time_s":0/' {} +
sed -i -E 's/time="[0-9.]+"/time="0"/g' ./*.junit.xml
# The progress lines come in the order the workers finish, each with its time.
for f in ./batch-*.err; do
  sed -E 's/\[[0-9]+\/[0-9]+\]/[n]/; s/\([0-9.]+ s\)/(t s)/' "$f" | LC_ALL=C sort >"$f.sorted"
  mv "$f.sorted" "$f"
done
{
  sha256sum ./*.mcap ./sim-*.json ./sample*.json ./golden*.json ./drive*.json
  find ./batch-* -type f -print0 | xargs -0 sha256sum
} | grep -v ' ./drive.mcap$' | sed 's| \./| |' | LC_ALL=C sort -k2
