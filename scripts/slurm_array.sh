#!/usr/bin/env bash
# A Slurm job array over a study: one `jointkin smooth` per trial, then one
# summary. Usage (from the repository, after scripts/build.sh):
#
#   STUDY=/data/study OUT=/data/study_out scripts/slurm_array.sh submit
#
# which lists the trials, submits an array of that size running this script
# with SLURM_ARRAY_TASK_ID set, and a dependent job that summarises.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
jk="${JOINTKIN:-$root/build/jointkin}"
: "${STUDY:?set STUDY to the study folder}"
: "${OUT:?set OUT to the output folder}"
METHOD="${METHOD:-smooth}"
list="$OUT/trials.txt"

case "${1:-task}" in
  submit)
    mkdir -p "$OUT"
    "$jk" batch "$STUDY" -o "$OUT" --list > "$list"
    n=$(wc -l < "$list")
    [ "$n" -gt 0 ] || { echo "no trials below $STUDY" >&2; exit 2; }
    job=$(sbatch --parsable --array=1-"$n" --cpus-per-task=2 --mem=2G \
          --export=ALL,STUDY="$STUDY",OUT="$OUT",METHOD="$METHOD" "$0" task)
    sbatch --dependency=afterany:"$job" --export=ALL,STUDY="$STUDY",OUT="$OUT",METHOD="$METHOD" \
           "$0" summarize
    ;;
  task)
    trial=$(sed -n "${SLURM_ARRAY_TASK_ID:?}p" "$list")
    rel="${trial#"$STUDY"/}"
    dir="$OUT/$(dirname "$rel")"
    name="$(basename "$rel" .csv)"
    mkdir -p "$dir"
    ref="${trial%.csv}_ref.csv"
    args=()
    [ -f "$ref" ] && args=(--ref "$ref")
    "$jk" -q "$METHOD" "$trial" -o "$dir/${name}_$METHOD.csv" \
      --report "$dir/${name}_$METHOD.json" "${args[@]}" > "$dir/${name}_$METHOD.log" 2>&1
    ;;
  summarize)
    "$jk" batch "$STUDY" --method "$METHOD" --summarize "$OUT"
    ;;
  *) echo "usage: STUDY=... OUT=... $0 submit|task|summarize" >&2; exit 2 ;;
esac
