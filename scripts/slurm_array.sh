#!/usr/bin/env bash
# A Slurm job array over a study: one `jointkin smooth` per trial, then one
# summary. Usage (from the repository, after scripts/build.sh):
#
#   STUDY=/data/study OUT=/data/study_out scripts/slurm_array.sh submit
#
# which lists the trials, submits an array of that size running this script
# with SLURM_ARRAY_TASK_ID set, and a dependent job that summarises.
# Paired per-sensor recordings: also set IMU1_TAG and IMU2_TAG (e.g. thigh,
# shank), as `jointkin batch --imu1-tag/--imu2-tag`.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
jk="${JOINTKIN:-$root/build/jointkin}"
: "${STUDY:?set STUDY to the study folder}"
: "${OUT:?set OUT to the output folder}"
METHOD="${METHOD:-smooth}"
list="$OUT/trials.txt"
tags=()
if [ -n "${IMU1_TAG:-}" ]; then tags=(--imu1-tag "$IMU1_TAG" --imu2-tag "${IMU2_TAG:?set IMU2_TAG too}"); fi

case "${1:-task}" in
  submit)
    mkdir -p "$OUT"
    "$jk" batch "$STUDY" -o "$OUT" --list "${tags[@]}" > "$list"
    n=$(wc -l < "$list")
    [ "$n" -gt 0 ] || { echo "no trials below $STUDY" >&2; exit 2; }
    job=$(sbatch --parsable --array=1-"$n" --cpus-per-task=2 --mem=2G \
          --export=ALL,STUDY="$STUDY",OUT="$OUT",METHOD="$METHOD",IMU1_TAG="${IMU1_TAG:-}",IMU2_TAG="${IMU2_TAG:-}" \
          "$0" task)
    sbatch --dependency=afterany:"$job" \
           --export=ALL,STUDY="$STUDY",OUT="$OUT",METHOD="$METHOD",IMU1_TAG="${IMU1_TAG:-}",IMU2_TAG="${IMU2_TAG:-}" \
           "$0" summarize
    ;;
  task)
    line=$(sed -n "${SLURM_ARRAY_TASK_ID:?}p" "$list")
    if [ ${#tags[@]} -gt 0 ]; then  # IMU1 <tab> IMU2 <tab> SUBFOLDER/NAME
      IFS=$'\t' read -r imu1 imu2 relname <<< "$line"
      input=(--imu1 "$imu1" --imu2 "$imu2")
      ref="$STUDY/${relname}_ref.csv"
    else
      relname="${line#"$STUDY"/}"
      relname="${relname%.csv}"
      input=("$line")
      ref="${line%.csv}_ref.csv"
    fi
    dir="$OUT/$(dirname "$relname")"
    name="$(basename "$relname")"
    mkdir -p "$dir"
    args=()
    [ -f "$ref" ] && args=(--ref "$ref")
    "$jk" -q "$METHOD" "${input[@]}" -o "$dir/${name}_$METHOD.csv" \
      --report "$dir/${name}_$METHOD.json" "${args[@]}" > "$dir/${name}_$METHOD.log" 2>&1
    ;;
  summarize)
    "$jk" batch "$STUDY" --method "$METHOD" --summarize "$OUT" "${tags[@]}"
    ;;
  *) echo "usage: STUDY=... OUT=... $0 submit|task|summarize" >&2; exit 2 ;;
esac
