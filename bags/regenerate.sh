#!/usr/bin/env bash
# Regenerate every golden bag in bags/ and the `kiro summary` JSON stored beside it.
# Run from the repository root (make golden). Records the commit in bags/COMMIT.
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PY:-.venv/bin/python}
export PYTHONPATH=.${PYTHONPATH:+:$PYTHONPATH}
kiro() { "$PY" -m kiro_hydraulic.cli.main "$@"; }

# case 1 (step wall, contact lost at 7.62 s): a window around the contact loss
for ctl in tank conventional; do
  kiro sim --scenario step_wall --controller "$ctl" --duration 9.0 --record-window 6.5 9.0 \
       --out "bags/step_wall_${ctl}.mcap" --quiet > /dev/null
done
# replay source for test_replay: from t = 0 (the nodes start from their initial state), loss moved to 4.0 s
kiro sim --scenario step_wall --controller tank --duration 5.0 --param scenario.loss_time_s=4.0 \
     --out bags/step_wall_tank_replay.mcap --quiet > /dev/null

for bag in bags/*.mcap; do
  kiro summary "$bag" --summary-json "${bag%.mcap}.json" > /dev/null
  kiro bag check "$bag" | sed -n 1p
done
{ git rev-parse HEAD; git status --porcelain config/ kiro_hydraulic/ | sed 's/^/dirty: /'; } > bags/COMMIT
ls -l bags/*.mcap
