#!/usr/bin/env bash
# A/B timing of two builds on a shared machine: both run AT ONCE, each pinned to its own
# core (taskset), cores swapped every round, so that a noisy neighbour slows both alike.
# One-thread work only (each side gets one core). Run one after the other, one binary's
# rounds swing by 15-25 % here; side by side, B/A stays within a few hundredths for the
# force pass and bench coupled (wider for 100 full steps: docs/performance.md).
#
#   benches/ab.sh criterion BENCH_A BENCH_B FILTER ROUNDS
#       two criterion bench executables (e.g. copies of target/release/deps/dem_kernels-*
#       built from two commits), one benchmark id (regex, e.g. 'contact_forces/10000$');
#       prints each round's median estimates and B/A
#   benches/ab.sh coupled SALTUS_A SALTUS_B ROUNDS [bench coupled options but --threads]
#       `saltus bench coupled --threads 1 --repeat 3` of two saltus binaries
# Since a974b8b the release profile (which `cargo bench` inherits) uses fat LTO: to compare
# code across that commit, build both sides with the same CARGO_PROFILE_RELEASE_* settings.
set -euo pipefail
usage() {
  sed -n '8,13p' "$0" >&2
  exit 2
}
[ $# -ge 1 ] || usage
mode=$1
shift
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
# runs "$@" for side A on core $1 and side B on core $2 at once; fails if either fails
pair() {
  local ca=$1 cb=$2
  shift 2
  taskset -c "$ca" "${A[@]}" >"$work/a.txt" 2>&1 &
  local pa=$!
  local rb=0
  taskset -c "$cb" "${B[@]}" >"$work/b.txt" 2>&1 || rb=$?
  local ra=0
  wait $pa || ra=$?
  if [ $ra -ne 0 ] || [ $rb -ne 0 ]; then
    echo "a side failed (A exit $ra, B exit $rb); its output:" >&2
    tail -5 "$work/a.txt" "$work/b.txt" >&2
    exit 1
  fi
}
case "$mode" in
criterion)
  [ $# -eq 4 ] || usage
  filter=$3 rounds=$4
  for r in $(seq 1 "$rounds"); do
    # each side its own criterion output folder (baselines and `change:` lines apart)
    A=(env CRITERION_HOME="$work/crit-a" "$1" --bench "$filter" --warm-up-time 1 --measurement-time 3 --noplot)
    B=(env CRITERION_HOME="$work/crit-b" "$2" --bench "$filter" --warm-up-time 1 --measurement-time 3 --noplot)
    pair $((r % 2)) $((1 - r % 2))
    # criterion's first "time: [low median high]" (on the id's line when the id is short),
    # the median with its unit
    med() { grep -E 'time: +\[' "$1" | head -1 | sed 's/.*time: *\[//' | awk '{print $3, $4}'; }
    ta=$(med "$work/a.txt" || true)
    tb=$(med "$work/b.txt" || true)
    if [ -z "$ta" ] || [ -z "$tb" ]; then
      echo "no benchmark matched '$filter' (or criterion printed no time)" >&2
      exit 1
    fi
    echo "$r $ta $tb" | awk '
      function us(v, u) { return v * (u == "ns" ? 1e-3 : u == "ms" ? 1e3 : u == "s" ? 1e6 : 1) }
      { a = us($2, $3); b = us($4, $5); printf "round %d: A %.1f us, B %.1f us, B/A %.3f\n", $1, a, b, b / a }'
  done
  ;;
coupled)
  [ $# -ge 3 ] || usage
  a=$1 b=$2 rounds=$3
  shift 3
  for r in $(seq 1 "$rounds"); do
    A=("$a" bench coupled --repeat 3 --threads 1 "$@")
    B=("$b" bench coupled --repeat 3 --threads 1 "$@")
    pair $((r % 2)) $((1 - r % 2))
    echo "round $r A: $(grep -E '^coupled' "$work/a.txt" | sed 's/ list_builds.*//')"
    echo "round $r B: $(grep -E '^coupled' "$work/b.txt" | sed 's/ list_builds.*//')"
  done
  ;;
*) usage ;;
esac
