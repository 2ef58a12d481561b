#!/usr/bin/env bash
# The QC report's figures in docs/foxglove.md (issue 16): the real drive processed with
# --smooth, its page made by `dgkf report` (with every figure as SVG), and PNGs of the page
# and of each figure rendered by headless Chromium (Debian's `chromium`).
#
#   scripts/report_figures.sh      # writes docs/img/report/*.png
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
shared="$root/../shared"
cargo build --release --quiet --manifest-path "$root/Cargo.toml"
bin="$root/target/release/dgkf"
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
out="$root/docs/img/report"
mkdir -p "$out"
cd "$work"
ln -s "$shared/data/drive_0708.mcap" drive_0708.mcap
"$bin" process drive_0708.mcap -o drive_0708.out.mcap --smooth --no-passthrough
"$bin" report drive_0708.out.mcap -o drive_0708.html --svg-dir svg
shoot() { # FILE PNG WIDTH HEIGHT
  chromium --headless --no-sandbox --disable-gpu --disable-quic --no-first-run \
    --disable-background-networking --disable-component-update --disable-sync \
    --hide-scrollbars --user-data-dir="$work/profile" --window-size="$3,$4" \
    --screenshot="$2" "file://$1" 2> /dev/null
}
# The page's top: the run, the accounting and the first figures.
shoot "$work/drive_0708.html" "$out/page.png" 1000 1800
for f in svg/*.svg; do
  name="$(basename "$f" .svg)"
  read -r w h < <(sed -n 's/^<svg width="\([0-9]*\)" height="\([0-9]*\)".*/\1 \2/p' "$f")
  shoot "$work/$f" "$out/$name.png" "$w" "$h"
done
ls -1 "$out"
