#!/usr/bin/env bash
# Batch speed and memory on this machine (issue 15; docs/performance.md, "Batches"): 8 logs
# (`imu-drive-ros` seeds 1–8, the simulated strapdown drive as a ROS 2 recording) through
#   A. taskset to one core: dgkf batch --jobs 1   (the one-core baseline)
#   B. dgkf batch --jobs 1                         (one log at a time, its stages on the cores)
#   C. dgkf batch --jobs 2                         (two logs at a time)
# each timed with /usr/bin/time (wall s, peak RSS), and one `dgkf process` of the first log for
# the single-log peak. Prints the speedups C/A and C/B and checks the batch's peak RSS against
# jobs × the single-log peak + 20 MB (exit 1 when above).
#
#   scripts/batch_speedup.sh [path/to/dgkf] [rounds]   (default target/release/dgkf, 3 rounds:
#                                                      the median of each; ~2 min)
set -euo pipefail
cd "$(dirname "$0")/.."
DGKF=$(realpath "${1:-target/release/dgkf}")
ROUNDS=${2:-3}
command -v taskset >/dev/null || { echo "needs taskset (util-linux)" >&2; exit 1; }
[ -x /usr/bin/time ] || { echo "needs /usr/bin/time (Debian: time)" >&2; exit 1; }
D=$(mktemp -d /tmp/dgkf-batch-speed.XXXXXX)
trap 'rm -rf "$D"' EXIT
mkdir -p "$D/logs"
for s in 1 2 3 4 5 6 7 8; do
  "$DGKF" simulate --scenario imu-drive-ros --seed "$s" -o "$D/logs/drive-$s.mcap" 2>/dev/null
done
# One timed run: prints "wall_s peak_kb".
timed() {
  rm -rf "$D/out"
  /usr/bin/time -f "%e %M" -o "$D/time" "$@" >/dev/null 2>&1 || { echo "failed: $*" >&2; exit 1; }
  cat "$D/time"
}
median() { sort -g | awk '{a[NR]=$1} END {print a[int((NR+1)/2)]}'; }
declare -A WALL RSS
for case in single A B C; do
  : > "$D/$case.wall"; : > "$D/$case.rss"
done
for _ in $(seq "$ROUNDS"); do
  for case in single A B C; do
    case $case in
      single) r=$(timed "$DGKF" process "$D/logs/drive-1.mcap" -o "$D/single.mcap") ;;
      A) r=$(timed taskset -c 0 "$DGKF" batch "$D/logs" --out-dir "$D/out" --jobs 1 --force) ;;
      B) r=$(timed "$DGKF" batch "$D/logs" --out-dir "$D/out" --jobs 1 --force) ;;
      C) r=$(timed "$DGKF" batch "$D/logs" --out-dir "$D/out" --jobs 2 --force) ;;
    esac
    echo "${r% *}" >> "$D/$case.wall"
    echo "${r#* }" >> "$D/$case.rss"
  done
done
for case in single A B C; do
  WALL[$case]=$(median < "$D/$case.wall")
  RSS[$case]=$(sort -g "$D/$case.rss" | tail -1)
done
echo "cores: $(nproc); median of $ROUNDS rounds; peak RSS: the largest of the rounds"
printf '%-44s %8s s %8.1f MB\n' "dgkf process (one log)" "${WALL[single]}" "$(echo "${RSS[single]}/1024" | bc -l)"
printf '%-44s %8s s %8.1f MB\n' "A: taskset -c 0 dgkf batch --jobs 1 (8 logs)" "${WALL[A]}" "$(echo "${RSS[A]}/1024" | bc -l)"
printf '%-44s %8s s %8.1f MB\n' "B: dgkf batch --jobs 1 (8 logs)" "${WALL[B]}" "$(echo "${RSS[B]}/1024" | bc -l)"
printf '%-44s %8s s %8.1f MB\n' "C: dgkf batch --jobs 2 (8 logs)" "${WALL[C]}" "$(echo "${RSS[C]}/1024" | bc -l)"
printf 'speedup C over A (two cores over one): %.2fx\n' "$(echo "${WALL[A]}/${WALL[C]}" | bc -l)"
printf 'speedup C over B (--jobs 2 over --jobs 1): %.2fx\n' "$(echo "${WALL[B]}/${WALL[C]}" | bc -l)"
LIMIT=$(( 2 * RSS[single] + 20 * 1024 ))
if [ "${RSS[C]}" -gt "$LIMIT" ]; then
  echo "peak RSS of --jobs 2: ${RSS[C]} kB > 2 × ${RSS[single]} + 20 MB = $LIMIT kB" >&2
  exit 1
fi
echo "peak RSS of --jobs 2: ${RSS[C]} kB <= 2 × single + 20 MB = $LIMIT kB"
