#!/usr/bin/env bash
# Runs every check and every test of waymark, exactly as CI does.
#
#   scripts/test.sh            # fmt, clippy (default and all features), tests, docs, demo
#
# It installs what the tests need when it is missing (Debian packages, via apt-get, as
# root or with sudo). Build products go to $CARGO_TARGET_DIR (default:
# ~/.cache/waymark-target) so that repeated runs and CI reuse them.
set -euo pipefail
cd "$(dirname "$0")/.."

export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$HOME/.cache/waymark-target}"
export CARGO_TERM_COLOR="${CARGO_TERM_COLOR:-never}"

step() { printf '\n==> %s\n' "$*"; }

step "toolchain"
cargo --version
rustup component list --installed 2>/dev/null | grep -E 'clippy|rustfmt' || true
if ! cargo fmt --version >/dev/null 2>&1; then rustup component add rustfmt; fi
if ! cargo clippy --version >/dev/null 2>&1; then rustup component add clippy; fi

step "system packages"
# The sweep plot's text needs DejaVu Sans (without it that test skips with a message).
if [ ! -f /usr/share/fonts/truetype/dejavu/DejaVuSans.ttf ]; then
  if [ "$(id -u)" -eq 0 ]; then
    apt-get update -qq && apt-get install -y -qq fonts-dejavu-core
  elif command -v sudo >/dev/null 2>&1; then
    sudo apt-get update -qq && sudo apt-get install -y -qq fonts-dejavu-core
  else
    echo "warning: fonts-dejavu-core is missing and cannot be installed; the sweep plot test will skip"
  fi
fi

step "format"
cargo fmt --all --check

step "clippy (default features)"
cargo clippy --workspace --all-targets --locked -- -D warnings

step "clippy (all features)"
cargo clippy --workspace --all-targets --all-features --locked -- -D warnings

step "tests (default features)"
cargo test --workspace --locked

step "tests (all features)"
cargo test --workspace --all-features --locked

step "docs"
RUSTDOCFLAGS="-D warnings" cargo doc --workspace --no-deps --locked

step "the demo runs to arrival"
out="$(mktemp -d)"
cargo run --locked -q -p waymark -- demo --out "$out" | tail -n 5
test -s "$out/demo.png"
rm -rf "$out"

echo
echo "all checks passed"
