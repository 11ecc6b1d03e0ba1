#!/usr/bin/env bash
# Usage: scripts/compare-runs.sh BIN OUT — runs the quick pipeline, a sharded quick pipeline with merge,
# and a few single commands into OUT, for byte-for-byte comparison across refactors.
set -euo pipefail
BIN=$1; OUT=$2; CFG="$(cd "$(dirname "$0")/.." && pwd)/configs/quick.toml"
rm -rf "$OUT"; mkdir -p "$OUT"
$BIN --run-dir "$OUT/quick" run --config $CFG > "$OUT/quick.stdout" 2> "$OUT/quick.stderr"
S="$OUT/sharded"
$BIN --run-dir "$S" run --config $CFG --until pretrain > /dev/null 2>&1
$BIN --run-dir "$S" run --config $CFG --shard 1/2 > /dev/null 2>&1
$BIN --run-dir "$S" run --config $CFG --shard 2/2 > /dev/null 2>&1
$BIN merge "$S" > /dev/null 2>&1
$BIN --run-dir "$S" run --config $CFG --shard 1/2 > /dev/null 2>&1
$BIN --run-dir "$S" run --config $CFG --shard 2/2 > /dev/null 2>&1
$BIN merge "$S" > "$OUT/merge.stdout" 2>&1
$BIN --run-dir "$S" run --config $CFG > "$OUT/sharded-run.stdout" 2>&1
$BIN --run-dir "$OUT/quick" --config $CFG rollout --controller policy:$OUT/quick/train/uphill/hrl/policy.safetensors --platform pitch:7 --episodes 2 --record "$OUT/rollout.mcap" > "$OUT/rollout.stdout" 2>&1 || echo "rollout failed" > "$OUT/rollout.stdout"
$BIN --run-dir "$OUT/quick" --config $CFG --json train --stage downhill --method feedback --episodes 2 --trials 2 > "$OUT/train-json.stdout" 2>/dev/null
$BIN --run-dir "$OUT/quick" --config $CFG --set train.eval_episodes=1 sweep-feedback --stage uphill > "$OUT/sweep.stdout" 2>&1 || true
echo done
