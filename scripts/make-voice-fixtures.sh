#!/usr/bin/env bash
# Regenerates tests/fixtures/wav/: synthetic speech for the recognizer tests.
#   scripts/make-voice-fixtures.sh [OUT_DIR]      (default tests/fixtures/wav)
# espeak-ng, 2 voices x 2 speeds, clean and with noise at 10 dB SNR (white at 130 wpm,
# pink at 190 wpm)
# (sox -R: repeatable noise), 16 kHz mono s16, 0.3 s of silence on each side, and
# manifest.tsv (file, voice, speed, noise, text, in_grammar). Also conversation-104.wav
# for the app's closed-loop test on the demo building, and conversation-willow-kitchen.wav
# for the walk through the Willow Garage office (tests/fixtures/sites/willow).
# Requires: espeak-ng, sox.
set -euo pipefail
cd "$(dirname "$0")/.."
out="${1:-tests/fixtures/wav}"
mkdir -p "$out"
tmp="$(mktemp -d)"
trap 'rm -rf "$tmp"' EXIT

voices=(en-us en-gb-x-rp+f3)
speeds=(130 190)
# Clean and one noise per speed (white for the slow, pink for the fast speech), which keeps
# the fixtures under 8 MB.
noise_for_speed() { if [[ $1 == 130 ]]; then echo white; else echo pink; fi; }
in_grammar=(
  "take me to room one oh four"
  "go to the restroom"
  "take me to the nearest restroom"
  "yes"
  "no"
  "cancel"
  "where am i"
  "repeat"
)
out_of_grammar=(
  "turn left slowly"
  "what time is it"
  "call my daughter"
  "open the window please"
  "how is the weather today"
)

fmt=(-r 16000 -c 1 -b 16 -e signed-integer)

# speak VOICE SPEED TEXT OUT: synthesise, convert, pad.
speak() {
  espeak-ng -v "$1" -s "$2" -w "$tmp/raw.wav" "$3"
  sox -R "$tmp/raw.wav" "${fmt[@]}" "$4" pad 0.3 0.3
}

# rms FILE: RMS amplitude as sox's stat reports it.
rms() { sox "$1" -n stat 2>&1 | awk '/RMS +amplitude/ {print $3}'; }

# add_noise CLEAN KIND OUT: KIND noise at 10 dB SNR.
add_noise() {
  local dur g
  dur="$(soxi -D "$1")"
  sox -R -n "${fmt[@]}" "$tmp/noise.wav" synth "$dur" "${2}noise" vol 0.5
  g="$(awk -v s="$(rms "$1")" -v n="$(rms "$tmp/noise.wav")" 'BEGIN {printf "%.6f", s / (n * sqrt(10))}')"
  sox -R -m -v 1 "$1" -v "$g" "$tmp/noise.wav" "${fmt[@]}" "$3"
}

slug() { echo "$1" | tr ' ' '-'; }

manifest="$out/manifest.tsv"
printf 'file\tvoice\tspeed\tnoise\ttext\tin_grammar\n' > "$manifest"
for voice in "${voices[@]}"; do
  vslug="${voice//+/-}"
  for speed in "${speeds[@]}"; do
    for kind in in out; do
      if [[ $kind == in ]]; then list=("${in_grammar[@]}"); flag=true; else list=("${out_of_grammar[@]}"); flag=false; fi
      for text in "${list[@]}"; do
        base="$vslug-$speed-$(slug "$text")"
        speak "$voice" "$speed" "$text" "$tmp/clean.wav"
        for noise in clean "$(noise_for_speed "$speed")"; do
          file="$base-$noise.wav"
          if [[ $noise == clean ]]; then
            cp "$tmp/clean.wav" "$out/$file"
          else
            add_noise "$tmp/clean.wav" "$noise" "$out/$file"
          fi
          printf '%s\t%s\t%s\t%s\t%s\t%s\n' "$file" "$voice" "$speed" "$noise" "$text" "$flag" >> "$manifest"
        done
      done
    done
  done
done

# The conversation of the app's closed-loop test.
speak en-us 160 "take me to room one oh four" "$tmp/a.wav"
speak en-us 160 "yes" "$tmp/b.wav"
sox -R -n "${fmt[@]}" "$tmp/s3.wav" trim 0 3
sox -R -n "${fmt[@]}" "$tmp/s2.wav" trim 0 2
sox -R "$tmp/a.wav" "$tmp/s3.wav" "$tmp/b.wav" "$tmp/s2.wav" "${fmt[@]}" "$out/conversation-104.wav"
# A real building: the kitchen of the Willow Garage office.
speak en-us 160 "take me to the kitchen" "$tmp/k.wav"
sox -R "$tmp/k.wav" "$tmp/s3.wav" "$tmp/b.wav" "$tmp/s2.wav" "${fmt[@]}" "$out/conversation-willow-kitchen.wav"
echo "$(($(wc -l < "$manifest") - 1)) fixtures, conversation-104.wav and conversation-willow-kitchen.wav in $out ($(du -sh "$out" | cut -f1))"
