#!/usr/bin/env bash
# CTest `package`: install the build tree, build tests/consumer against it and
# check it gives the CLI's angles; then the same from the .deb (cpack -G DEB,
# unpacked into a scratch root), with `jointkin --version` run from there.
# Usage: package_test.sh SOURCE_DIR BUILD_DIR [PYTHON]
set -euo pipefail
src=$1
build=$2
PYTHON=${3:-}  # the Python the module is built for; empty = no module
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
trial=$src/sample_data/sim_gait.csv
"$build/jointkin" -q smooth "$trial" -o "$tmp/cli.csv"

python_same() {  # SITE NAME: the installed module gives the CLI's angles
  [ -n "${PYTHON:-}" ] || return 0
  PYTHONPATH="$1" "$PYTHON" -c "
import sys, jointkin
assert jointkin.__file__.startswith(sys.argv[1]), jointkin.__file__
t = jointkin.read_trial(sys.argv[2])
r = jointkin.smooth(t['acc1'], t['gyr1'], t['acc2'], t['gyr2'], t['rate_hz'], t=t['t'])
jointkin.write_angles_csv(sys.argv[3], r)" "$1" "$trial" "$tmp/$2.py.csv"
  cmp "$tmp/cli.csv" "$tmp/$2.py.csv"
  echo "package: python3 -c 'import jointkin' from $1 gives the CLI's angles"
}

consumer() {  # PREFIX NAME: build the consumer against PREFIX and compare
  cmake -S "$src/tests/consumer" -B "$tmp/$2" -DCMAKE_PREFIX_PATH="$1" >"$tmp/$2.log" 2>&1 ||
    { cat "$tmp/$2.log"; exit 1; }
  cmake --build "$tmp/$2" >>"$tmp/$2.log" 2>&1 || { cat "$tmp/$2.log"; exit 1; }
  "$tmp/$2/consumer" "$trial" >"$tmp/$2.csv"
  cmp "$tmp/cli.csv" "$tmp/$2.csv"
  echo "package: consumer against $1 gives the CLI's angles"
}

cmake --install "$build" --prefix "$tmp/prefix" >/dev/null
for f in bin/jointkin lib/libjointkin.a include/jointkin/jointkin.hpp share/jointkin/plot.py \
         lib/cmake/jointkin/jointkinConfig.cmake lib/cmake/jointkin/jointkinConfigVersion.cmake; do
  test -e "$tmp/prefix/$f" || { echo "package: $f not installed"; exit 1; }
done
if command -v help2man >/dev/null; then test -s "$tmp/prefix/share/man/man1/jointkin.1"; fi
consumer "$tmp/prefix" installed
python_same "$tmp/prefix/lib/python3/dist-packages" installed
# The installed binary finds its plot script, also after the prefix moved.
mv "$tmp/prefix" "$tmp/moved"
env -u JOINTKIN_PLOT_SCRIPT "$tmp/moved/bin/jointkin" -q evaluate "$tmp/cli.csv" \
  --ref "$src/sample_data/sim_gait_ref.csv" --plot "$tmp/plots" -o "$tmp/eval.json"
ls "$tmp/plots"/*.png >/dev/null

(cd "$tmp" && cpack -G DEB --config "$build/CPackConfig.cmake" -B "$tmp/deb" >"$tmp/cpack.log" 2>&1) ||
  { cat "$tmp/cpack.log"; exit 1; }
deb=$(ls "$tmp"/deb/*.deb)
dpkg-deb -I "$deb" | grep -E "Package|Version|Depends"
dpkg-deb -x "$deb" "$tmp/root"
"$tmp/root/usr/bin/jointkin" --version | grep -q "jointkin "
"$tmp/root/usr/bin/jointkin" -q smooth "$trial" -o "$tmp/deb.csv"
cmp "$tmp/cli.csv" "$tmp/deb.csv"
consumer "$tmp/root/usr" deb
python_same "$tmp/root/usr/lib/python3/dist-packages" deb
echo "package: $(basename "$deb") installs and runs"
