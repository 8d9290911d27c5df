#!/usr/bin/env bash
# A/B timing of two builds on a shared machine: both run AT ONCE, each pinned to its own
# core (taskset), cores swapped every round, so that a noisy neighbour slows both alike.
# One-thread work only (each side gets one core). Sequential runs of one binary here swing
# by 15-25 % within minutes; run side by side, the ratio B/A repeats to a few per cent.
#
#   benches/ab.sh criterion BENCH_A BENCH_B FILTER ROUNDS
#       two criterion bench executables (e.g. copies of target/release/deps/dem_kernels-*
#       built from two commits), one benchmark id (regex, e.g. 'contact_forces/10000$');
#       prints each round's median estimates and B/A
#   benches/ab.sh coupled SALTUS_A SALTUS_B ROUNDS [bench coupled options...]
#       `saltus bench coupled --threads 1 --repeat 3` of two saltus binaries
set -euo pipefail
mode=${1:?mode: criterion or coupled}
shift
case "$mode" in
criterion)
  a=$1 b=$2 filter=$3 rounds=$4
  for r in $(seq 1 "$rounds"); do
    ca=$((r % 2)) cb=$((1 - r % 2))
    taskset -c $ca "$a" --bench "$filter" --warm-up-time 1 --measurement-time 3 --noplot >/tmp/ab_a.txt 2>&1 &
    taskset -c $cb "$b" --bench "$filter" --warm-up-time 1 --measurement-time 3 --noplot >/tmp/ab_b.txt 2>&1
    wait
    # criterion's first "time: [low median high]" (on the id's line when the id is short),
    # the median with its unit
    med() { grep -E 'time: +\[' "$1" | head -1 | sed 's/.*time: *\[//' | awk '{print $3, $4}'; }
    ta=$(med /tmp/ab_a.txt)
    tb=$(med /tmp/ab_b.txt)
    echo "$r $ta $tb" | awk '
      function us(v, u) { return v * (u == "ns" ? 1e-3 : u == "ms" ? 1e3 : u == "s" ? 1e6 : 1) }
      { a = us($2, $3); b = us($4, $5); printf "round %d: A %.1f us, B %.1f us, B/A %.3f\n", $1, a, b, b / a }'
  done
  ;;
coupled)
  a=$1 b=$2 rounds=$3
  shift 3
  for r in $(seq 1 "$rounds"); do
    ca=$((r % 2)) cb=$((1 - r % 2))
    taskset -c $ca "$a" bench coupled --repeat 3 --threads 1 "$@" >/tmp/ab_a.txt 2>&1 &
    taskset -c $cb "$b" bench coupled --repeat 3 --threads 1 "$@" >/tmp/ab_b.txt 2>&1
    wait
    echo "round $r A: $(grep -E '^coupled' /tmp/ab_a.txt | sed 's/ list_builds.*//')"
    echo "round $r B: $(grep -E '^coupled' /tmp/ab_b.txt | sed 's/ list_builds.*//')"
  done
  ;;
*)
  echo "mode must be criterion or coupled" >&2
  exit 2
  ;;
esac
