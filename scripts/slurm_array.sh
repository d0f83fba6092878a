#!/usr/bin/env bash
# A study on a Slurm cluster: job arrays of one trial per task, then one
# summary job. Usage (from the repository, after scripts/build.sh):
#
#   STUDY=/data/study OUT=/data/study_out scripts/slurm_array.sh submit
#   OUT=/data/study_out scripts/slurm_array.sh wait      # until the last submit's jobs end
#
# `submit` lists the trials a run would do (`jointkin batch --list --pending
# --sizes`: no report yet, or one older than the trial), groups them by the
# CPUs and memory their size needs, submits one array per group (each task
# runs `jointkin batch STUDY -o OUT --trial FILE`, what the local batch runs
# for that trial) and a summary job after all of them (`batch --summarize`),
# whatever their outcome. A re-submit does only what is missing or stale.
# One submit at a time per output folder: a second one is refused while the
# first's jobs are queued or running.
#
# Environment: METHOD (smooth | filter, default smooth); IMU1_TAG and
# IMU2_TAG for paired per-sensor recordings (as batch --imu1-tag/--imu2-tag);
# FORCE=1 redoes every trial; CPUS and MEM_MB override the per-task request
# (default from the trial's size, below); JOINTKIN the executable; sbatch's
# own SBATCH_* variables (SBATCH_PARTITION, SBATCH_TIMELIMIT, ...) pass on.
#
# Per-task request, from docs/performance.md (`jointkin smooth` end to end:
# 413 MB at 42,000 samples, 1385 MB at 360,000 -> about 300 MB + 3.1 kB per
# sample of a two-sensor trial; a chain counts sensors / 2 times its samples):
# memory 1.5 times that, rounded up to 256 MB (at least 512 MB); 2 CPUs from
# 60,000 such samples (10 minutes at 100 Hz), else 1.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
jk="${JOINTKIN:-$root/build/jointkin}"
: "${OUT:?set OUT to the output folder}"
METHOD="${METHOD:-smooth}"
state="$OUT/.slurm"
tags=()
if [ -n "${IMU1_TAG:-}" ]; then tags=(--imu1-tag "$IMU1_TAG" --imu2-tag "${IMU2_TAG:?set IMU2_TAG too}"); fi
force=()
if [ "${FORCE:-0}" = 1 ]; then force=(--force); fi
die() { echo "slurm_array.sh: $1" >&2; exit "${2:-1}"; }

# The jobs of the last submit still known to Slurm (queued, running, or
# finishing), one id per line.
live_jobs() {
  [ -s "$state/jobs" ] || return 0
  local all
  all=$(squeue -h -o '%F' 2>/dev/null) || die "squeue failed: is Slurm reachable?"
  grep -Fxf <(tr ' ' '\n' < "$state/jobs" | grep .) <<< "$all" | sort -u || true
}

case "${1:-}" in
  submit)
    : "${STUDY:?set STUDY to the study folder}"
    [ -d "$STUDY" ] || die "STUDY=$STUDY: not a folder" 2
    for v in CPUS MEM_MB; do
      [[ -z "${!v:-}" || "${!v}" =~ ^[1-9][0-9]*$ ]] || die "$v=${!v}: give a whole number above 0" 2
    done
    command -v sbatch >/dev/null 2>&1 || die "sbatch not found: run this on a Slurm submit host" 2
    # What the tasks need, in their environment (--export=ALL: a path with a
    # comma would split sbatch's --export=NAME=VALUE list).
    export STUDY OUT METHOD IMU1_TAG="${IMU1_TAG:-}" IMU2_TAG="${IMU2_TAG:-}" FORCE="${FORCE:-0}" \
      JOINTKIN="$jk"
    mkdir -p "$state"
    exec 9> "$state/lock"
    flock -n 9 || die "another submit to $OUT is running; try again when it is done"
    live=$(live_jobs)
    [ -z "$live" ] || die "jobs of an earlier submit to $OUT are still queued or running ($(echo $live)): wait for them (slurm_array.sh wait) or scancel them"
    "$jk" batch "$STUDY" -o "$OUT" --method "$METHOD" --list --pending --sizes \
      "${tags[@]}" "${force[@]}" > "$state/pending.txt"
    # A summary made before this submit would be stale once tasks run.
    rm -f "$OUT/summary.csv" "$OUT/summary.md" "$state"/group_*.txt
    # Group the trials by request: file <TAB> cpus <TAB> MB.
    awk -F'\t' -v paired="${#tags[@]}" -v cpus="${CPUS:-}" -v mem="${MEM_MB:-}" '
      { n = paired ? $4 : $2; s = paired ? $5 : $3; eff = n * s / 2.0
        m = 1.5 * (300 + 3.1e-3 * eff); m = 256 * int((m + 255) / 256); if (m < 512) m = 512
        c = eff >= 60000 ? 2 : 1
        if (cpus != "") c = cpus; if (mem != "") m = mem
        print $1 "\t" c "\t" m }' "$state/pending.txt" > "$state/requests.txt"
    ids=()
    n_total=0
    while IFS=$'\t' read -r c m; do
      group="$state/group_${c}cpu_${m}mb.txt"
      awk -F'\t' -v c="$c" -v m="$m" '$2 == c && $3 == m { print $1 }' "$state/requests.txt" > "$group"
      n=$(wc -l < "$group")
      n_total=$((n_total + n))
      id=$(LIST="$group" sbatch --parsable --job-name=jointkin-trials --array=1-"$n" \
             --cpus-per-task="$c" --mem="${m}M" --output="$state/task_%A_%a.out" --export=ALL \
             "$0" task)
      id="${id%%;*}"
      ids+=("$id")
      echo "slurm_array.sh: array $id: $n trials, $c CPU(s) and $m MB each" >&2
    done < <(cut -f2,3 "$state/requests.txt" | sort -u)
    dep=()
    if ((${#ids[@]})); then dep=(--dependency="afterany:$(IFS=:; echo "${ids[*]}")"); fi
    sid=$(sbatch --parsable --job-name=jointkin-summary "${dep[@]}" --output="$state/summary_%j.out" \
            --export=ALL "$0" summarize)
    sid="${sid%%;*}"
    echo "${ids[*]} $sid" > "$state/jobs"
    echo "slurm_array.sh: $n_total trial(s) to run; summary job $sid writes $OUT/summary.csv" >&2
    ;;
  task)
    : "${STUDY:?}" "${LIST:?}" "${SLURM_ARRAY_TASK_ID:?not a Slurm array task}"
    file=$(sed -n "${SLURM_ARRAY_TASK_ID}p" "$LIST")
    [ -n "$file" ] || die "task $SLURM_ARRAY_TASK_ID: no line in $LIST"
    # exec: Slurm's SIGTERM (scancel, a time limit) reaches the batch, which
    # stops the trial and logs it as interrupted.
    # Its allocation's CPUs, not the node's cores; one, as the local batch
    # gives each trial when trials run in parallel: the smoother's windows
    # follow its threads, and with them its last digits.
    exec "$jk" batch "$STUDY" -o "$OUT" --method "$METHOD" --trial "$file" \
      --threads "${SLURM_CPUS_PER_TASK:-1}" "${tags[@]}" "${force[@]}"
    ;;
  summarize)
    : "${STUDY:?}"
    exec "$jk" batch "$STUDY" --method "$METHOD" --summarize "$OUT" "${tags[@]}"
    ;;
  wait)
    [ -s "$state/jobs" ] || die "no submit recorded in $OUT" 2
    deadline=$(( $(date +%s) + ${TIMEOUT:-0} ))
    while [ -n "$(live_jobs)" ]; do
      if [ "${TIMEOUT:-0}" -gt 0 ] && [ "$(date +%s)" -ge "$deadline" ]; then
        die "the jobs of $OUT did not end within ${TIMEOUT} s: $(echo $(live_jobs))"
      fi
      sleep 1
    done
    [ -f "$OUT/summary.csv" ] || die "the jobs ended without a summary (see $state/summary_*.out)"
    echo "slurm_array.sh: done: $OUT/summary.csv" >&2
    ;;
  *) echo "usage: STUDY=... OUT=... $0 submit | OUT=... $0 wait" >&2; exit 2 ;;
esac
