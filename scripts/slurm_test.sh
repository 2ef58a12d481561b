#!/usr/bin/env bash
# The Slurm example of docs/usage.md for real (issue 15): a one-node Slurm on this machine
# (Debian's slurm-wlm and munge, installed when missing; needs root) runs
# docs/examples/slurm-array.sbatch as `sbatch --array=0-2` over a batch of 10 logs (one of them
# broken), `dgkf batch merge` joins the three shard summaries, and the merged summary must
# equal the one-machine batch's byte for byte but for the wall times and peak RSS lines.
#
#   scripts/slurm_test.sh [path/to/dgkf]      (default target/debug/dgkf; ~1 min)
#
# The recipe is ../shared/SLURM.md's. Exit 0 when equal; 1 with the reason otherwise.
set -euo pipefail
cd "$(dirname "$0")/.."
DGKF=$(realpath "${1:-target/debug/dgkf}")
fail() { echo "slurm test: $*" >&2; exit 1; }
[ "$(id -u)" = 0 ] || fail "needs root (it starts munged, slurmctld and slurmd)"
if ! command -v sbatch >/dev/null || ! command -v slurmctld >/dev/null || ! command -v munged >/dev/null; then
  apt-get update -qq || fail "apt-get update failed"
  DEBIAN_FRONTEND=noninteractive apt-get install -y -qq slurm-wlm munge >/dev/null \
    || fail "apt-get install slurm-wlm munge failed"
fi
D=$(mktemp -d /tmp/dgkf-slurm.XXXXXX)
PIDS=()
cleanup() {
  for p in "${PIDS[@]}"; do kill "$p" 2>/dev/null || true; done
  wait 2>/dev/null || true
  rm -rf "$D"
}
trap cleanup EXIT
mkdir -p /run/munge && chown munge:munge /run/munge
pgrep -x munged >/dev/null || su -s /bin/sh munge -c /usr/sbin/munged
munge -n | unmunge | grep -q "STATUS: *Success" || fail "munge does not work"
H=$(hostname)
mkdir -p "$D/state" "$D/spool"
cat > "$D/slurm.conf" <<CONF
ClusterName=dgkftest
SlurmctldHost=$H
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
StateSaveLocation=$D/state
SlurmdSpoolDir=$D/spool
SlurmctldPidFile=$D/slurmctld.pid
SlurmdPidFile=$D/slurmd.pid
SlurmctldPort=6917
SlurmdPort=6918
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SchedulerType=sched/backfill
SelectType=select/cons_tres
ReturnToService=2
NodeName=$H CPUs=$(nproc) State=UNKNOWN
PartitionName=debug Nodes=ALL Default=YES MaxTime=INFINITE State=UP
CONF
export SLURM_CONF="$D/slurm.conf"
slurmctld -D -f "$SLURM_CONF" > "$D/slurmctld.log" 2>&1 &
PIDS+=($!)
sleep 2
slurmd -D -f "$SLURM_CONF" > "$D/slurmd.log" 2>&1 &
PIDS+=($!)
for _ in $(seq 60); do
  sinfo -h -o %T 2>/dev/null | grep -q idle && break
  sleep 1
done
sinfo -h -o %T 2>/dev/null | grep -q idle \
  || { tail -5 "$D/slurmctld.log" "$D/slurmd.log" >&2; fail "the node did not come up"; }
# The batch: 9 simulated logs in two folders, the shipped sample, one broken file.
mkdir -p "$D/logs/basic" "$D/logs/turns"
for s in 1 2 3 4; do
  "$DGKF" simulate --scenario paper-basic --seed "$s" -o "$D/logs/basic/$s.mcap" 2>/dev/null
  "$DGKF" simulate --scenario paper-turns --seed "$s" -o "$D/logs/turns/$s.mcap" 2>/dev/null
done
cp data/sample.mcap "$D/logs/"
echo "not an MCAP file" > "$D/logs/broken.mcap"
one=0
"$DGKF" batch "$D/logs" --recursive --out-dir "$D/one" --summary "$D/one.json" 2>/dev/null || one=$?
[ "$one" = 2 ] || fail "the one-machine batch exited $one, not 2 (the broken log)"
LOGS="$D/logs" OUT="$D/out" DGKF="$DGKF" sbatch --wait --array=0-2 --export=ALL \
  -o "$D/task.%a.log" docs/examples/slurm-array.sbatch > "$D/sbatch.out" \
  || { cat "$D"/task.*.log >&2 || true; fail "sbatch --array failed: $(cat "$D/sbatch.out")"; }
merged=0
"$DGKF" batch merge "$D"/out/shard-{0,1,2}.json --summary "$D/merged.json" 2>/dev/null || merged=$?
[ "$merged" = 2 ] || fail "the merge exited $merged, not 2"
# The one-machine run wrote into another folder: its paths differ by that folder's name.
strip() { grep -v -e '"wall_time_s":' -e '"peak_rss_kb":' "$1" | sed "s|$D/one/|$D/out/|g"; }
diff <(strip "$D/one.json") <(strip "$D/merged.json") > "$D/diff" \
  || { head -20 "$D/diff" >&2; fail "the merged summary differs from the one-machine batch's"; }
echo "slurm test: sbatch --array=0-2 over $(grep -c '^    {' "$D/merged.json") logs, merged summary equal to the one-machine batch's"
