#!/bin/sh
# Runs the naohrl pipeline as N shards in background processes on one machine, then merges
# (README, "Scaling out"). Every option after N goes to each naohrl call, e.g.
#
#   scripts/local-shards.sh 2 --config configs/quick.toml
#
# Steps: `run --until pretrain` once (the shared steps); N background `run --shard I/N`
# (training), wait, `merge`; N background `run --shard I/N` again (robustness, which needs
# the merged policies), wait, `merge` (stamps the steps, writes report.md).
# Environment: NAOHRL (the binary, default target/release/naohrl), THREADS (threads per
# shard, default 1), LOG_DIR (one log per shard and phase, default naohrl-shard-logs).
set -eu
if [ $# -lt 1 ]; then
    echo "usage: $0 N [naohrl options...]" >&2
    exit 2
fi
N=$1
shift
NAOHRL=${NAOHRL:-target/release/naohrl}
THREADS=${THREADS:-1}
LOG_DIR=${LOG_DIR:-naohrl-shard-logs}
mkdir -p "$LOG_DIR"

"$NAOHRL" "$@" run --until pretrain

# One phase: N shards at once, then a merge. $1 names the phase (for the logs).
phase() {
    name=$1
    shift
    pids=""
    i=1
    while [ "$i" -le "$N" ]; do
        "$NAOHRL" "$@" --threads "$THREADS" run --shard "$i/$N" \
            >"$LOG_DIR/$name-shard-$i-of-$N.log" 2>&1 &
        pids="$pids $!"
        i=$((i + 1))
    done
    failed=0
    for pid in $pids; do
        wait "$pid" || failed=1
    done
    if [ "$failed" -ne 0 ]; then
        echo "$0: a $name shard failed: see $LOG_DIR/$name-shard-*.log" >&2
        exit 1
    fi
    "$NAOHRL" "$@" merge
}

phase train "$@"
phase robustness "$@"
