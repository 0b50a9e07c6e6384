#!/usr/bin/env bash
# End to end, as a user runs it: `proxypose track VIDEO` as a fresh process
# (start, decoding, tracking, smoothing, writing), for one or more builds of
# the binary, interleaved run by run so that load from other work falls on
# all of them alike. Prints the median ms a frame per video and binary, and
# the median start-up (`proxypose --version`).
#
#   scripts/bench-e2e.sh [-n RUNS] BIN... -- VIDEO...
#
# e.g. an older commit against this one:
#   git worktree add /tmp/old <commit> && (cd /tmp/old && cargo build --release -p proxypose)
#   scripts/bench-e2e.sh /tmp/old/target/release/proxypose target/release/proxypose -- \
#     generator-native/assets/demo/proxy.mp4 ../shared/data/cases/fast-53/video.mp4
set -euo pipefail
runs=7
if [ "${1:-}" = "-n" ]; then runs=$2; shift 2; fi
bins=()
while [ $# -gt 0 ] && [ "$1" != "--" ]; do bins+=("$1"); shift; done
[ "${1:-}" = "--" ] || { echo "usage: $0 [-n RUNS] BIN... -- VIDEO..." >&2; exit 2; }
shift
[ ${#bins[@]} -gt 0 ] && [ $# -gt 0 ] || { echo "usage: $0 [-n RUNS] BIN... -- VIDEO..." >&2; exit 2; }
out=$(mktemp -d)
trap 'rm -rf "$out"' EXIT
now() { date +%s%N; }
median() { tr ' ' '\n' | grep . | sort -n | awk '{a[NR]=$1} END {print a[int((NR+1)/2)]}'; }
for i in "${!bins[@]}"; do echo "binary $((i + 1)): ${bins[$i]}"; done
printf '%-44s %7s' video frames
for i in "${!bins[@]}"; do printf ' %14s' "binary $((i + 1))"; done
echo
for v in "$@"; do
  frames=$(ffprobe -v error -count_frames -select_streams v:0 -show_entries stream=nb_read_frames -of csv=p=0 "$v")
  declare -A t=()
  for _ in $(seq "$runs"); do
    for b in "${bins[@]}"; do
      s=$(now)
      "$b" track "$v" --out "$out/track.json" > /dev/null 2>&1 || { echo "$b failed on $v" >&2; exit 1; }
      t[$b]="${t[$b]:-} $(( ($(now) - s) / 1000 ))"
    done
  done
  name=$v; [ ${#name} -gt 44 ] && name=...${name: -41}
  printf '%-44s %7s' "$name" "$frames"
  for b in "${bins[@]}"; do
    printf ' %14s' "$(echo "${t[$b]}" | median | awk -v f="$frames" '{printf "%.2f ms/f", $1 / 1000 / f}')"
  done
  echo
  unset t
done
printf '%-52s' 'start-up (proxypose --version)'
for b in "${bins[@]}"; do
  s=""
  for _ in $(seq "$runs"); do a=$(now); "$b" --version > /dev/null; s="$s $(( ($(now) - a) / 1000 ))"; done
  printf ' %14s' "$(echo "$s" | median | awk '{printf "%.1f ms", $1 / 1000}')"
done
echo
