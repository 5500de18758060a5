#!/usr/bin/env bash
# Runs every check and every test of waymark, exactly as CI does.
#
#   scripts/test.sh            # fmt, clippy (default and all features), tests, the .deb, docs, demo
#
# It installs what the tests need when it is missing (Debian packages, via apt-get, as
# root or with sudo). Build products go to $CARGO_TARGET_DIR (default:
# ~/.cache/waymark-target) so that repeated runs and CI reuse them.
set -euo pipefail
cd "$(dirname "$0")/.."

export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$HOME/.cache/waymark-target}"
export CARGO_TERM_COLOR="${CARGO_TERM_COLOR:-never}"

start=$SECONDS
# Each step prints the seconds since the start and the load average, and the busiest
# processes, so that a slow CI log shows where the time went and whether something else
# was using the cores.
step() {
  printf '\n==> [%4d s, load %s] %s\n' "$((SECONDS - start))" "$(cut -d' ' -f1-3 /proc/loadavg 2>/dev/null)" "$*"
  ps -eo pcpu=,etimes=,comm= --sort=-pcpu 2>/dev/null | head -n 3 | sed 's/^/    busiest: /' || true
}

step "toolchain"
cargo --version
rustup component list --installed 2>/dev/null | grep -E 'clippy|rustfmt' || true
if ! cargo fmt --version >/dev/null 2>&1; then rustup component add rustfmt; fi
if ! cargo clippy --version >/dev/null 2>&1; then rustup component add clippy; fi

step "system packages"
# The sweep plot's text needs DejaVu Sans (without it that test skips with a message).
# The `opencv` feature (clippy and tests run with --all-features) needs OpenCV 4.6 with
# its contrib modules, and clang + libclang for the binding generator.
missing=()
if [ ! -f /usr/share/fonts/truetype/dejavu/DejaVuSans.ttf ]; then missing+=(fonts-dejavu-core); fi
# The voice features (all-features runs) need PocketSphinx with its US English model and
# test data, libespeak-ng, speech-dispatcher with its espeak-ng module, ALSA headers, and
# sox + espeak-ng for the fixtures script; flite and festival with three voices for the
# speech evaluation set (scripts/make-eval-set.sh).
for pkg in libopencv-dev clang libclang-dev pkg-config \
  libpocketsphinx-dev pocketsphinx-en-us pocketsphinx-testdata \
  espeak-ng libespeak-ng-dev speech-dispatcher speech-dispatcher-espeak-ng libspeechd-dev \
  libasound2-dev sox flite festival festvox-kallpc16k festvox-kdlpc16k festvox-us-slt-hts; do
  if ! dpkg-query -W -f='${Status}' "$pkg" 2>/dev/null | grep -q "install ok installed"; then
    missing+=("$pkg")
  fi
done
if [ "${#missing[@]}" -gt 0 ]; then
  echo "installing: ${missing[*]}"
  if [ "$(id -u)" -eq 0 ]; then
    apt-get update -qq && apt-get install -y -qq "${missing[@]}"
  elif command -v sudo >/dev/null 2>&1; then
    sudo apt-get update -qq && sudo apt-get install -y -qq "${missing[@]}"
  else
    echo "warning: missing ${missing[*]} and cannot install them; the sweep plot test will"
    echo "skip, and the all-features steps need libopencv-dev, clang and libclang-dev"
  fi
fi

step "libvosk (PyPI wheel vosk==0.3.45)"
# The `vosk` feature links libvosk.so from the PyPI wheel; build.rs files find it through
# $VOSK_LIB_DIR (search path + rpath). Fetched once into the cache.
export VOSK_LIB_DIR="${VOSK_LIB_DIR:-$HOME/.cache/waymark-vosk/0.3.45}"
scripts/fetch-vosk.sh "$VOSK_LIB_DIR"

step "speech evaluation set"
# Synthesised once into the cache (about 1.5 minutes on two cores, 66 MB); the speech tests score its
# held-out part.
export WAYMARK_EVAL_DIR="${WAYMARK_EVAL_DIR:-$HOME/.cache/waymark-eval/v1}"
if [ ! -s "$WAYMARK_EVAL_DIR/manifest.tsv" ]; then
  scripts/make-eval-set.sh "$WAYMARK_EVAL_DIR" 2>/dev/null | tail -n 1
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

step "Debian package (cargo-deb, the test build's profile) and its contents"
# The release package is `scripts/build-deb.sh`; CI builds it from the dev profile to
# reuse the test build, and checks what it installs.
deb="$(PROFILE=dev scripts/build-deb.sh | tail -n 1)"
scripts/check-deb.sh "$deb"

step "docs"
RUSTDOCFLAGS="-D warnings" cargo doc --workspace --no-deps --locked

step "the demo runs to arrival"
out="$(mktemp -d)"
cargo run --locked -q -p waymark -- demo --out "$out" | tail -n 5
test -s "$out/demo.png"
rm -rf "$out"

echo
echo "all checks passed in $((SECONDS - start)) s"
