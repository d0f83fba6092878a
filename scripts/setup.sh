#!/usr/bin/env bash
# Installs what jointkin needs from Debian packages; quick and silent when
# everything is already there (checks with dpkg before calling apt-get).
set -euo pipefail

packages=(cmake g++ make libeigen3-dev libceres-dev libcli11-dev libspdlog-dev libfccp-dev
          libgtest-dev libbenchmark-dev nlohmann-json3-dev time python3-numpy python3-scipy
          python3-matplotlib python3-dev pybind11-dev python3-pybind11 python3-pytest help2man
          dpkg-dev file)
# `setup.sh fuzz`: also what scripts/fuzz.sh needs (clang with libFuzzer).
if [ "${1:-}" = fuzz ]; then packages+=(clang libfuzzer-14-dev); fi
# `setup.sh slurm`: also a Slurm controller, node daemon and munge, for the
# one-node Slurm of tests/slurm (Slurm.EndToEnd).
if [ "${1:-}" = slurm ]; then packages+=(slurm-wlm munge); fi
missing=()
for p in "${packages[@]}"; do
  if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
    missing+=("$p")
  fi
done
if ((${#missing[@]} == 0)); then
  exit 0
fi
sudo=""
if [ "$(id -u)" -ne 0 ]; then sudo="sudo"; fi
echo "setup: installing ${missing[*]}" >&2
$sudo apt-get update -qq
DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq --no-install-recommends "${missing[@]}" >&2
