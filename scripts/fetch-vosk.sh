#!/usr/bin/env bash
# Unpacks libvosk.so (Vosk 0.3.45, from the PyPI wheel) into DIR, for the `vosk` feature:
#   scripts/fetch-vosk.sh [DIR] && export VOSK_LIB_DIR=DIR
# DIR defaults to ~/.cache/waymark-vosk/0.3.45, where the build scripts look when
# VOSK_LIB_DIR is unset. Idempotent: does nothing when DIR/libvosk.so is already there.
set -euo pipefail
dir="${1:-$HOME/.cache/waymark-vosk/0.3.45}"
version=0.3.45
if [[ -s "$dir/libvosk.so" && -f "$dir/.vosk-$version" ]]; then
  exit 0
fi
mkdir -p "$dir"
tmp="$(mktemp -d)"
trap 'rm -rf "$tmp"' EXIT
python3 -m pip download --quiet --no-deps --only-binary=:all: "vosk==$version" -d "$tmp"
wheel="$(ls "$tmp"/vosk-*.whl)"
python3 - "$wheel" "$tmp" <<'PY'
import sys, zipfile
with zipfile.ZipFile(sys.argv[1]) as z:
    z.extract("vosk/libvosk.so", sys.argv[2])
PY
mv "$tmp/vosk/libvosk.so" "$dir/libvosk.so.part"
mv "$dir/libvosk.so.part" "$dir/libvosk.so"
touch "$dir/.vosk-$version"
echo "libvosk.so $version in $dir"
