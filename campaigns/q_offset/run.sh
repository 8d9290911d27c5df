#!/usr/bin/env bash
# The Q offset study of issue 9 §2 (docs/q_offset.md): one change at a time from the
# aeolian base. The stiffness x4 and Cundall-Strack variants are the Theta = 0.035 runs of
# campaigns/sensitivity; the old drag splitting needs the saltus binary of commit 8dbfb64
# (before the drag integrator), given as OLD_SALTUS, which reads the same scene once
# `stiffness: 3e5` is written as a plain number (it is).
#   bash campaigns/q_offset/run.sh OUT [SALTUS] [OLD_SALTUS]
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
out=${1:?usage: run.sh OUT [SALTUS] [OLD_SALTUS]}
saltus=${2:-saltus}
old=${3:-}
mkdir -p "$out"
run() { [ -f "$out/$1/summary.json" ] || "$saltus" run "$here/$1.ron" --out "$out/$1" --quiet --force || true; }
run deep_bed &
run long_box
wait
if [ -n "$old" ] && [ ! -f "$out/old_splitting/summary.json" ]; then
  # the pre-integrator binary: kick-relax-drift drag splitting, same scene
  "$old" run "$here/base.ron" --out "$out/old_splitting" --quiet || true
fi
