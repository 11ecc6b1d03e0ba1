#!/bin/bash
# Submits the naohrl pipeline to Slurm as two job arrays of N tasks (README, "Scaling
# out"). Run it from the project directory on a login node; every option after N goes to
# each naohrl call, e.g.
#
#   SBATCH_ARGS="--partition=cpu --time=24:00:00" CPUS=4 scripts/slurm.sh 50 --config configs/paper.toml
#
# Jobs, each waiting for the previous one to succeed (--dependency=afterok):
#   1. prep:   naohrl run --until pretrain             (collect, fit-hgp, pretrain, once)
#   2. train:  array 1-N, naohrl run --shard $SLURM_ARRAY_TASK_ID/N   (its trials)
#   3. merge:  naohrl merge                             (training outputs, stamps)
#   4. robust: array 1-N, naohrl run --shard $SLURM_ARRAY_TASK_ID/N   (its robustness rounds)
#   5. merge:  naohrl merge                             (robustness outputs, report.md)
# The run directory must be on a file system every node sees (shards write per-trial files
# into it). Environment: NAOHRL (the binary, default $PWD/target/release/naohrl), CPUS
# (cores and naohrl threads per task, default 1), SBATCH_ARGS (extra sbatch options).
set -euo pipefail
if [ $# -lt 1 ]; then
    echo "usage: $0 N [naohrl options...]" >&2
    exit 2
fi
N=$1
shift
NAOHRL=${NAOHRL:-$PWD/target/release/naohrl}
CPUS=${CPUS:-1}
SBATCH_ARGS=${SBATCH_ARGS:-}
# The options, quoted for the shell that runs --wrap.
opts=""
for arg in "$@"; do
    opts="$opts '${arg//\'/\'\\\'\'}'"
done
naohrl="'$NAOHRL'$opts --threads $CPUS"

submit() {
    # shellcheck disable=SC2086 # SBATCH_ARGS is a list of options
    sbatch --parsable --chdir="$PWD" --cpus-per-task="$CPUS" $SBATCH_ARGS "$@" | cut -d';' -f1
}

prep=$(submit --job-name=naohrl-prep --wrap="$naohrl run --until pretrain")
train=$(submit --job-name=naohrl-train --array="1-$N" --dependency="afterok:$prep" \
    --wrap="$naohrl run --shard \${SLURM_ARRAY_TASK_ID}/$N")
merge_train=$(submit --job-name=naohrl-merge --dependency="afterok:$train" \
    --wrap="$naohrl merge")
robust=$(submit --job-name=naohrl-robust --array="1-$N" --dependency="afterok:$merge_train" \
    --wrap="$naohrl run --shard \${SLURM_ARRAY_TASK_ID}/$N")
merge_all=$(submit --job-name=naohrl-merge --dependency="afterok:$robust" \
    --wrap="$naohrl merge")
echo "submitted: prep $prep, training array $train, merge $merge_train," \
    "robustness array $robust, merge $merge_all"
