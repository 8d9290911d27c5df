#!/usr/bin/env bash
# The contact-law sensitivity study of issue 9 §2 (docs/sensitivity.md): four campaigns
# (aeolian s = 2000, Ga = 10 and subaqueous s = 2.65, Ga = 20; viscous-Coulomb at k and 4k,
# Cundall-Strack spring at k; three Theta each) and four rest checks below threshold.
#   bash campaigns/sensitivity/run.sh OUT [SALTUS]     (about 40 minutes on 2 cores)
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
out=${1:?usage: run.sh OUT [SALTUS]}
saltus=${2:-saltus}
mkdir -p "$out"
for c in subaqueous_vc subaqueous_spring aeolian_vc aeolian_spring; do
  "$saltus" sweep "$here/$c.campaign.ron" --out "$out/$c" --jobs 2 --quiet || true
  "$saltus" analyze "$out/$c" --out "$out/$c/analysis" || true
done
for r in rest_subaqueous_vc rest_subaqueous_spring rest_aeolian_vc rest_aeolian_spring; do
  if [ ! -f "$out/$r/summary.json" ]; then
    "$saltus" run "$here/$r.ron" --out "$out/$r" --quiet --force || true
  fi
done
