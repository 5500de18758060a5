#!/usr/bin/env bash
# Builds the helmet's Debian package: the `full` feature set, the systemd unit, udev rules,
# /etc/waymark/waymark.toml, the ALSA names, RIG.md, and libvosk.so beside the binary.
#
#   scripts/build-deb.sh              # release build → $CARGO_TARGET_DIR/debian/waymark_*.deb
#   PROFILE=dev scripts/build-deb.sh  # the test build's profile (what CI checks, faster)
#
# Installs cargo-deb 3.8 with `cargo install --locked` when it is missing. Prints the path
# of the .deb on its last line.
set -euo pipefail
cd "$(dirname "$0")/.."
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$HOME/.cache/waymark-target}"
profile="${PROFILE:-release}"
case "$profile" in
  dev) out_dir=debug ;;
  *) out_dir="$profile" ;;
esac
vosk="${VOSK_LIB_DIR:-$HOME/.cache/waymark-vosk/0.3.45}"
scripts/fetch-vosk.sh "$vosk"
export VOSK_LIB_DIR="$vosk"
if ! cargo deb --version >/dev/null 2>&1; then
  cargo install --locked cargo-deb --version 3.8.0
fi
cargo build --locked -p waymark --features full --profile "$profile" >&2
# The package's asset `target/release/libvosk.so` (cargo-deb maps target/release/ to the
# profile's output folder).
cp "$vosk/libvosk.so" "$CARGO_TARGET_DIR/$out_dir/libvosk.so"
mkdir -p "$CARGO_TARGET_DIR/debian"
cargo deb -p waymark --no-build --profile "$profile" --output "$CARGO_TARGET_DIR/debian/" >&2
ls -t "$CARGO_TARGET_DIR"/debian/waymark_*.deb | head -n 1
