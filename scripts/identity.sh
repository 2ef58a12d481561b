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
# peak_rss_kb is the one field of a report that differs between identical runs.
sed -i -E 's/"peak_rss_kb": *[0-9]+/"peak_rss_kb":0/' ./*.json
sha256sum ./*.mcap ./*.json | grep -v ' ./drive.mcap$' | sed 's| \./| |' | LC_ALL=C sort -k2
