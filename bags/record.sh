#!/usr/bin/env bash
# Re-record the bags shipped in bags/ with closed_loop (guidance_node + sim_vehicle over DDS).
#
#   make bags            (sources .venv and install/setup.bash, then runs this script)
#   bash bags/record.sh  (the same, from an environment where closed_loop and replay run)
#
# For each bag: closed_loop records bags/<name>/ (rosbag2, MCAP), the guidance_node parameters
# closed_loop gave the node are written to bags/<name>.params.yaml, and the new bag must pass
# `replay --compare` before it replaces the old one. Nothing is replaced when a step fails.
# Environment: ROS_DOMAIN_ID (default 57), RTF (real-time factor, default 5), BIN (directory
# of the installed executables, default install/deepc_avoidance/lib/deepc_avoidance), ONLY
# (record only the bags named in it, e.g. ONLY=crossing_mover).
# A scenario whose sonar.output is scan (scan_*) runs closed_loop --sensor scan:
# sim_vehicle publishes raw LaserScans, sonar_obstacles turns them into the obstacle list the
# guidance consumes, and the bag holds sonar/scan too.
set -euo pipefail

cd "$(dirname "$0")/.."
BIN=${BIN:-install/deepc_avoidance/lib/deepc_avoidance}
RTF=${RTF:-5}
export ROS_DOMAIN_ID=${ROS_DOMAIN_ID:-57}
PY=${PYTHON:-python3}

# name            scenario                                     method
BAGS=(
  "crossing_mover       config/scenarios/crossing_mover.yaml       geometric"
  "strong_cross_current config/scenarios/strong_cross_current.yaml geometric"
  "two_overlapping      config/scenarios/two_overlapping.yaml      geometric"
  "scan_crossing_mover  config/scenarios/scan_crossing_mover.yaml  geometric"
  "scan_scanning_sonar  config/scenarios/scan_scanning_sonar.yaml  geometric"
)
if [ -n "${ONLY:-}" ]; then
  kept=()
  for entry in "${BAGS[@]}"; do
    read -r name _ <<<"$entry"
    [[ " $ONLY " == *" $name "* ]] && kept+=("$entry")
  done
  BAGS=("${kept[@]}")
fi

work=$(mktemp -d bags/.record.XXXXXX)
trap 'rm -rf "$work"' EXIT

for entry in "${BAGS[@]}"; do
  read -r name scenario method <<<"$entry"
  echo "record.sh: $name ($scenario, $method, real-time factor $RTF)"
  "$BIN/closed_loop" --scenario "$scenario" --method "$method" --real-time-factor "$RTF" \
    --record "$work/$name" --summary "$work/$name.summary.json"
  # The parameters closed_loop passes to guidance_node (same function), as a params file.
  "$PY" - "$scenario" "$method" "$work/$name.params.yaml" <<'EOF'
import sys
from deepc_avoidance.cli.closed_loop import guidance_command
from deepc_avoidance.sim.scenario import load_scenario
scenario, method, out = sys.argv[1:]
cmd = guidance_command(load_scenario(scenario), method)
pairs = [cmd[i + 1] for i, arg in enumerate(cmd) if arg == '-p']
lines = ['# guidance_node parameters of the closed_loop run that recorded this bag.',
         f'# scenario: {scenario}', 'guidance_node:', '  ros__parameters:']
for pair in pairs:
    key, value = pair.split(':=', 1)
    if key != 'use_sim_time':
        lines.append(f'    {key}: {value}')
with open(out, 'w', encoding='utf-8') as stream:
    stream.write('\n'.join(lines) + '\n')
EOF
  "$BIN/replay" "$work/$name" --params "$work/$name.params.yaml" --compare --no-progress
done

for entry in "${BAGS[@]}"; do
  read -r name _ _ <<<"$entry"
  rm -rf "bags/$name"
  mv "$work/$name" "bags/$name"
  mv "$work/$name.params.yaml" "bags/$name.params.yaml"
done
du -sh bags/*/ | sed 's/^/record.sh: /'
