#!/usr/bin/env bash
# The offline demo: build, list the registered tools, extract the blocks' centre points from
# the bundled RGB-D frame, validate the bundled stacking plan against the live registry, and
# solve it into a UR5e trajectory that avoids everything the frame's depth sees.
# Writes trex-out/{reps.json,plan.json,plan.transcript.json,trajectory.json}.
set -euo pipefail
cd "$(dirname "$0")"
cargo build --release --workspace
host() { ./target/release/trex-host --plugins registry.d "$@"; }
frame=tests/fixtures/frames/blocks
mkdir -p trex-out
echo "== registered tools"
host tools
echo "== CenterPointExtractor on $frame (world frame; truth in $frame/truth.json)"
host extract --tool CenterPointExtractor --frame "$frame" --objects "red block,green block" --json | tee trex-out/reps.json
echo "== the bundled plan, validated against the registry"
host plan --instruction "put the red block on the green block" --frame "$frame" --plan host/assets/plans/stack-blocks.json -o trex-out/plan.json
echo "== solved"
host solve --plan trex-out/plan.json --reps trex-out/reps.json --frame "$frame" -o trex-out/trajectory.json
