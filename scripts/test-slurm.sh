#!/usr/bin/env bash
# `proxypose batch` under a real Slurm: a one-node cluster of this machine
# (Debian's slurm-wlm 22.05 and munge; proctrack/linuxproc, task/none,
# select/cons_tres, no GPU), its daemons started by this script as its own
# processes with their files in a temporary folder, and stopped by their
# PIDs on exit whatever happens. It submits scripts/slurm/proxypose-array.sbatch
# as a 2-task array over 5 jobs (the tiny model; one job with a missing
# video), checks every output and status file, resubmits, and checks that
# nothing is redone.
#
# Installs slurm-wlm and munge with apt when missing (root or sudo). Skips,
# saying why, when they cannot be installed or the daemons do not start;
# SKIP_SLURM=1 skips it; REQUIRE_SLURM=1 (CI) makes such a skip a failure.
# KEEP_SLURM_WORK=1 keeps the temporary folder (the
# daemons' logs, the tasks' output).
set -euo pipefail
cd "$(dirname "$0")/.."
ROOT=$PWD

if [ -n "${SKIP_SLURM:-}" ]; then
  echo "test-slurm: skipped (SKIP_SLURM is set)" >&2
  exit 0
fi
skip() {
  if [ -n "${REQUIRE_SLURM:-}" ]; then
    echo "test-slurm: FAILED (REQUIRE_SLURM is set): $*" >&2
    exit 1
  fi
  echo "test-slurm: skipped: $*" >&2
  exit 0
}
fail() {
  echo "test-slurm: FAILED: $*" >&2
  exit 1
}

need_apt=()
for pkg in slurm-wlm munge; do
  dpkg -s "$pkg" >/dev/null 2>&1 || need_apt+=("$pkg")
done
if [ ${#need_apt[@]} -gt 0 ]; then
  SUDO=""
  if [ "$(id -u)" -ne 0 ]; then
    sudo -n true 2>/dev/null || skip "${need_apt[*]} not installed and no root or sudo to install them"
    SUDO="sudo -n"
  fi
  echo "test-slurm: installing ${need_apt[*]}" >&2
  { $SUDO apt-get update -qq &&
    DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends "${need_apt[@]}" >/dev/null; } ||
    skip "apt-get could not install ${need_apt[*]}"
fi
for cmd in munged slurmctld slurmd sbatch squeue sinfo; do
  command -v "$cmd" >/dev/null 2>&1 || skip "$cmd not found after installing slurm-wlm and munge"
done
if [ "$(id -u)" -ne 0 ]; then
  skip "the daemons run as root here (slurmd starts the tasks as their user); run as root"
fi

if [ -z "${ORT_DYLIB_PATH:-}" ]; then
  ORT_DYLIB_PATH="$(ORT_VENV="${ORT_VENV:-$ROOT/.ort/venv}" scripts/setup-ort.sh)"
fi
export ORT_DYLIB_PATH
# Built with the Python package selected too, as scripts/test-python.sh
# builds it (which scripts/test.sh runs first): the same features, so the
# binary is not compiled a second time (only the binary's crates are built).
cargo build --release -p proxypose -p proxypose-python --bin proxypose
BIN=$ROOT/target/release/proxypose

WORK=$(mktemp -d /tmp/proxypose-slurm.XXXXXX)
chmod 700 "$WORK"
PIDS=()
cleanup() {
  local rc=$?
  # The daemons, newest first, by the PIDs this script started.
  local i pid
  for ((i = ${#PIDS[@]} - 1; i >= 0; i--)); do
    pid=${PIDS[$i]}
    kill -TERM "$pid" 2>/dev/null || true
  done
  for pid in "${PIDS[@]}"; do
    for _ in $(seq 50); do
      kill -0 "$pid" 2>/dev/null || break
      sleep 0.1
    done
    kill -KILL "$pid" 2>/dev/null || true
    wait "$pid" 2>/dev/null || true
  done
  if [ $rc -ne 0 ] && [ -d "$WORK/log" ]; then
    for f in "$WORK"/log/*; do
      echo "---- $f (last lines)" >&2
      tail -n 20 "$f" >&2 || true
    done
  fi
  if [ -n "${KEEP_SLURM_WORK:-}" ]; then
    echo "test-slurm: kept $WORK" >&2
  else
    rm -rf "$WORK"
  fi
  exit $rc
}
trap cleanup EXIT
trap 'exit 130' INT TERM

mkdir -p "$WORK"/{munge,state,spool,log,data}
NODE=$(hostname -s)
# A private munge: its own key, socket, pid, log and seed files.
dd if=/dev/urandom of="$WORK/munge/munge.key" bs=1024 count=1 status=none
chmod 400 "$WORK/munge/munge.key"
SOCKET=$WORK/munge/munge.socket
munged -F --force --key-file="$WORK/munge/munge.key" --socket="$SOCKET" \
  --pid-file="$WORK/munge/munged.pid" --log-file="$WORK/log/munged.log" \
  --seed-file="$WORK/munge/munged.seed" >"$WORK/log/munged.out" 2>&1 &
PIDS+=($!)
for _ in $(seq 50); do [ -S "$SOCKET" ] && break; sleep 0.1; done
[ -S "$SOCKET" ] || skip "munged did not start (see its log)"

# Ports of their own, so that another cluster on this machine is untouched.
PORT=$((20000 + RANDOM % 20000))
export SLURM_CONF=$WORK/slurm.conf
cat >"$SLURM_CONF" <<CONF
ClusterName=proxypose-test
SlurmctldHost=$NODE(127.0.0.1)
SlurmctldPort=$PORT
SlurmdPort=$((PORT + 1))
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
CredType=cred/munge
AuthInfo=socket=$SOCKET
StateSaveLocation=$WORK/state
SlurmdSpoolDir=$WORK/spool
SlurmctldPidFile=$WORK/slurmctld.pid
SlurmdPidFile=$WORK/slurmd.pid
SlurmctldLogFile=$WORK/log/slurmctld.log
SlurmdLogFile=$WORK/log/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
MpiDefault=none
ReturnToService=2
NodeName=$NODE NodeAddr=127.0.0.1 CPUs=$(nproc) State=UNKNOWN
PartitionName=test Nodes=$NODE Default=YES MaxTime=INFINITE State=UP
CONF
slurmctld -D -f "$SLURM_CONF" >"$WORK/log/slurmctld.out" 2>&1 &
PIDS+=($!)
slurmd -D -f "$SLURM_CONF" >"$WORK/log/slurmd.out" 2>&1 &
PIDS+=($!)
state=""
for _ in $(seq 120); do
  state=$(sinfo -h -o %T 2>/dev/null | head -n 1 || true)
  [ "$state" = idle ] && break
  sleep 0.5
done
[ "$state" = idle ] || skip "the one-node Slurm cluster did not come up (node state: ${state:-none}; logs in $WORK/log, KEEP_SLURM_WORK=1 keeps them)"
echo "test-slurm: cluster up (node $NODE, port $PORT)" >&2

# The data: a source video, a proxy with a cube for the re-solve job, and
# five jobs (the third with a missing video).
DATA=$WORK/data
ffmpeg -loglevel error -f lavfi -i testsrc=size=64x64:rate=24 -frames:v 6 -pix_fmt yuv420p "$DATA/v.mp4"
"$BIN" demo --out "$WORK/demo" >/dev/null
"$BIN" render --gt "$WORK/demo/gt.json" --size 128x128 --out "$DATA/cube.mp4" >/dev/null
g='"steps": 1, "cfg": 1, "pad_short": true'
cat >"$DATA/jobs.jsonl" <<JOBS
{"id": "g1", "video": "v.mp4", "query": [32, 32], $g}
{"id": "g2", "video": "v.mp4", "query": [20, 40], $g, "save_inputs": true}
{"id": "g3", "video": "missing.mp4", "query": [32, 32], $g}
{"id": "g4", "video": "v.mp4", "query": [40, 20], $g, "seed": 7}
{"id": "p5", "proxy": "cube.mp4", "csv": true}
JOBS
OUT=$WORK/out
# The example with what this cluster lacks taken out (no GPU, no memory
# size); everything else as a user would submit it.
sed -e '/^#SBATCH --gres/d' -e '/^#SBATCH --mem/d' scripts/slurm/proxypose-array.sbatch >"$WORK/array.sbatch"

submit() { # $1: a name for the logs; waits for the array to end
  local id
  id=$(PROXYPOSE="$BIN" PROXYPOSE_DEVICE=cpu sbatch --parsable --array=1-2 --cpus-per-task=1 \
    --output="$WORK/log/$1-%A_%a.out" --chdir="$WORK" \
    "$WORK/array.sbatch" "$DATA/jobs.jsonl" "$OUT" --models "$ROOT/generator-native/tests/fixtures/tiny")
  id=${id%%;*}
  echo "test-slurm: submitted array $id ($1)" >&2
  for _ in $(seq 600); do
    [ -z "$(squeue -h -j "$id" 2>/dev/null)" ] && return 0
    sleep 0.5
  done
  fail "array $id did not finish in 300 s"
}
count() { # $1: event; lines of all status files with it
  cat "$OUT"/status/*.jsonl | grep -c "\"event\":\"$1\"" || true
}

submit first
ls "$OUT/status/0-of-2.jsonl" "$OUT/status/1-of-2.jsonl" >/dev/null || fail "status files missing: $(ls "$OUT/status")"
for f in g1/proxy.mp4 g2/proxy.mp4 g2/inputs/camera.json g4/proxy.mp4 p5/track.json p5/track.csv; do
  [ -s "$OUT/$f" ] || fail "$OUT/$f missing"
done
[ ! -e "$OUT/g3" ] || fail "g3 (missing video) has a folder"
[ "$(ls "$OUT/g1")" = proxy.mp4 ] || fail "g1 holds $(ls "$OUT/g1")"
[ "$(count started)" = 5 ] && [ "$(count done)" = 4 ] && [ "$(count failed)" = 1 ] ||
  fail "records: $(count started) started, $(count done) done, $(count failed) failed"
grep -q '"id":"g3".*"event":"failed".*missing.mp4: no such file' "$OUT/status/0-of-2.jsonl" ||
  fail "g3's failure is not in shard 0's file"
grep -q '"slurm_job":"[0-9]*_1"' "$OUT/status/0-of-2.jsonl" || fail "shard 0's records lack the Slurm task"
grep -q "model loaded once" "$WORK"/log/first-*_2.out || fail "task 2 did not load the model once"
status=$("$BIN" batch --status "$OUT" "$DATA/jobs.jsonl")
echo "$status" | grep -q "5 jobs: 4 done, 1 failed, 0 interrupted, 0 pending" || fail "--status says: $status"

touch "$WORK/marker"
submit again
[ "$(count started)" = 5 ] && [ "$(count done)" = 4 ] && [ "$(count skipped)" = 5 ] ||
  fail "resubmitted: $(count started) started, $(count done) done, $(count skipped) skipped"
changed=$(find "$OUT" -newer "$WORK/marker" -not -path "$OUT/status*" | head -n 5)
[ -z "$changed" ] || fail "the resubmission changed $changed"
grep -q "0 done, 0 failed, 3 skipped of 3 jobs; model not loaded" "$WORK"/log/again-*_1.out ||
  fail "task 1 of the resubmission: $(tail -n 3 "$WORK"/log/again-*_1.out)"
echo "test-slurm: ok (2-task array over 5 jobs, resubmission redid nothing)" >&2
