#!/usr/bin/env bash
# Builds the speech evaluation set: clean sentences from several synthesizer families and
# voices at three speeds, the noise beds, the real human recordings Debian ships, and
# manifest.tsv. Noise is mixed in memory by `waymark listen --manifest … --noise … --snr …`
# (and the tests), so the set stays small (about 60 MB) and every condition is repeatable.
#
#   scripts/make-eval-set.sh [OUT_DIR]      (default ~/.cache/waymark-eval/v1)
#
# The split is fixed here, by voice *and* by sentence:
#   tune     espeak-ng en-us, en-gb-x-rp+f3, en-us+m3; flite kal16; festival kal_diphone
#            × the tune sentences
#   heldout  flite awb, rms, slt (CMU ARCTIC, built from recordings of real speakers),
#            festival ked_diphone and cmu_us_slt_arctic_hts, espeak-ng en-gb-scotland+m4
#            × the held-out sentences; and the Debian PocketSphinx test recordings (real
#            people, all outside the grammar)
# Thresholds are tuned on `tune` only; the README reports `heldout`.
# Requires: espeak-ng, flite, festival (+ festvox-kallpc16k, festvox-kdlpc16k,
# festvox-us-slt-hts), sox, pocketsphinx-testdata. Deterministic: same tools, same files.
set -euo pipefail
out="${1:-$HOME/.cache/waymark-eval/v1}"
mkdir -p "$out/speech" "$out/noise"
tmp="$(mktemp -d)"
trap 'rm -rf "$tmp"' EXIT
fmt=(-r 16000 -c 1 -b 16 -e signed-integer)

# In the demo building's grammar. Tune and held-out sentences never overlap; both cover
# every kind of intent (requests by name and by category, numbers said several ways,
# answers, choices, commands, questions).
tune_in=(
  "take me to room one oh four"
  "go to the west restroom"
  "take me to the nearest restroom"
  "navigate to room one zero two"
  "go to the exit"
  "where is the water fountain"
  "take me to room one hundred and six"
  "go to room one oh eight"
  "where is the nearest exit"
  "yes"
  "yes please"
  "no"
  "no thanks"
  "cancel"
  "stop"
  "where am i"
  "repeat"
  "say that again"
  "help"
  "how far"
  "the first one"
  "the second one"
  "option three"
  "speak faster"
  "louder"
  "less detail"
  "pause guidance"
  "what is around me"
)
heldout_in=(
  "take me to room one oh seven"
  "go to room one ten"
  "navigate to the east restroom"
  "take me to the fire extinguisher"
  "go to room one hundred and three"
  "where is room one oh nine"
  "take me to the nearest water fountain"
  "go to the main entrance"
  "take me to room one zero five"
  "navigate to room one oh one"
  "where is the nearest restroom"
  "yeah"
  "correct"
  "nope"
  "never mind"
  "repeat that"
  "what can i say"
  "what is next"
  "how much further"
  "the third one"
  "the last one"
  "option two"
  "speak slower"
  "quieter"
  "more detail"
  "resume guidance"
)
tune_out=(
  "turn left slowly"
  "what time is it"
  "call my daughter"
  "open the window please"
  "how is the weather today"
  "take me to the library"
  "hello how are you"
  "i need a coffee"
  "is anyone there"
  "play some music"
  "the door is open"
  "where is the bus stop"
)
heldout_out=(
  "where did i put my keys"
  "excuse me"
  "can you hear me"
  "i am going home now"
  "see you tomorrow"
  "take me to the cafeteria"
  "go to room two oh five"
  "how many people are here"
  "the meeting starts at noon"
  "let us get some lunch"
  "turn on the lights"
  "what a nice day"
  "my phone is ringing"
)

speeds=(slow normal fast)
stretch() { case $1 in slow) echo 1.2 ;; normal) echo 1.0 ;; fast) echo 0.83 ;; esac; }
wpm() { case $1 in slow) echo 135 ;; normal) echo 165 ;; fast) echo 200 ;; esac; }

# synth FAMILY VOICE SPEED TEXT OUT (its scratch files are its own, so several run at once)
synth() {
  local family=$1 voice=$2 speed=$3 text=$4 dst=$5
  local raw="$tmp/raw-$BASHPID.wav" done="$tmp/out-$BASHPID.wav"
  case $family in
    espeak-ng) espeak-ng -v "$voice" -s "$(wpm "$speed")" -w "$raw" "$text" ;;
    flite) flite -voice "$voice" --setf duration_stretch="$(stretch "$speed")" -t "$text" -o "$raw" ;;
    festival)
      printf '%s\n' "$text" | text2wave -eval "(voice_$voice)" \
        -eval "(Parameter.set 'Duration_Stretch $(stretch "$speed"))" -o "$raw" ;;
  esac
  # Written beside, then renamed: an interrupted run never leaves half a file.
  sox -R "$raw" "${fmt[@]}" "$done" norm -3
  mv "$done" "$dst"
}

# The sentences are synthesised one per core at a time; any failure fails the script.
jobs_max="$(nproc 2>/dev/null || echo 2)"
spawn() {
  while (($(jobs -rp | wc -l) >= jobs_max)); do wait -n; done
  synth "$@" &
}
wait_all() {
  local p
  for p in $(jobs -p); do wait "$p"; done
}

manifest="$out/manifest.tsv"
printf 'file\tsplit\tfamily\tvoice\tspeed\tin_grammar\ttext\n' > "$manifest.tmp"
n=0
emit() { # split family voice list-name flag
  local split=$1 family=$2 voice=$3 flag=$5
  local -n list=$4
  for speed in "${speeds[@]}"; do
    for text in "${list[@]}"; do
      local file="speech/$family-${voice//+/-}-$speed-${text// /-}.wav"
      if [[ ! -s $out/$file ]]; then spawn "$family" "$voice" "$speed" "$text" "$out/$file"; fi
      printf '%s\t%s\t%s\t%s\t%s\t%s\t%s\n' "$file" "$split" "$family" "$voice" "$speed" "$flag" "$text" >> "$manifest.tmp"
      n=$((n + 1))
    done
  done
}
for v in "espeak-ng en-us" "espeak-ng en-gb-x-rp+f3" "espeak-ng en-us+m3" "flite kal16" "festival kal_diphone"; do
  read -r family voice <<< "$v"
  emit tune "$family" "$voice" tune_in true
  emit tune "$family" "$voice" tune_out false
done
for v in "flite awb" "flite rms" "flite slt" "festival ked_diphone" "festival cmu_us_slt_arctic_hts" "espeak-ng en-gb-scotland+m4"; do
  read -r family voice <<< "$v"
  emit heldout "$family" "$voice" heldout_in true
  emit heldout "$family" "$voice" heldout_out false
done
wait_all

# Real people (Debian's pocketsphinx-testdata), all outside the grammar: card names,
# digit strings, "go forward ten meters", audiobook sentences.
td=/usr/share/pocketsphinx/test/data
human() { # name source text
  local file="speech/human-$1.wav"
  if [[ ! -s $out/$file ]]; then
    case $2 in
      *.raw) sox -R -t raw -r 16000 -b 16 -e signed-integer -c 1 "$2" "${fmt[@]}" "$out/$file" ;;
      *) sox -R "$2" "${fmt[@]}" "$out/$file" ;;
    esac
  fi
  printf '%s\theldout\thuman\tdebian-testdata\tnatural\tfalse\t%s\n' "$file" "$3" >> "$manifest.tmp"
}
human goforward "$td/goforward.raw" "go forward ten meters"
human numbers "$td/numbers.raw" "numbers"
human something "$td/something.raw" "something"
human tidigits-2934z "$td/tidigits/dhd.2934z.raw" "two nine three four zero"
while read -r line; do
  id="${line##*(}"; id="${id%)}"
  text="$(sed -e 's/<s>//; s/<\/s>.*//; s/^ *//; s/ *$//' <<< "$line")"
  human "cards-$id" "$td/cards/$id.wav" "$text"
done < "$td/cards/cards.transcription"
for f in "$td"/librivox/*.wav; do
  human "librivox-$(basename "$f" .wav | sed 's/.*-//')" "$f" "audiobook sentence"
done

# Noise beds, 60 s each: stationary pink; ventilation (brown noise, low-passed, with the
# hum of a fan at 100 and 200 Hz); babble (six tune-set voices saying the tune-set
# chatter at once, looped — never a held-out voice or sentence).
if [[ ! -s $out/noise/pink.wav ]]; then
  sox -R -n "${fmt[@]}" "$out/noise/pink.wav" synth 60 pinknoise vol 0.3
fi
if [[ ! -s $out/noise/ventilation.wav ]]; then
  sox -R -n "${fmt[@]}" "$tmp/brown.wav" synth 60 brownnoise vol 0.5 lowpass 600
  sox -R -n "${fmt[@]}" "$tmp/hum.wav" synth 60 sine 100 sine 200 vol 0.02
  sox -R -m "$tmp/brown.wav" "$tmp/hum.wav" "${fmt[@]}" "$out/noise/ventilation.wav"
fi
if [[ ! -s $out/noise/babble.wav ]]; then
  tracks=()
  i=0
  for v in "espeak-ng en-us" "espeak-ng en-gb-x-rp+f3" "espeak-ng en-us+m3" "flite kal16" "festival kal_diphone" "espeak-ng en-us+f2"; do
    read -r family voice <<< "$v"
    parts=()
    for k in "${!tune_out[@]}"; do
      text="${tune_out[$(((k + i * 5) % ${#tune_out[@]}))]}"
      synth "$family" "$voice" normal "$text" "$tmp/b$i-$k.wav"
      parts+=("$tmp/b$i-$k.wav")
    done
    sox "${parts[@]}" "$tmp/track$i.wav" repeat 20 trim $((i * 3)) 60
    tracks+=("$tmp/track$i.wav")
    i=$((i + 1))
  done
  sox -R -m "${tracks[@]}" "${fmt[@]}" "$out/noise/babble.wav" norm -6
fi
mv "$manifest.tmp" "$manifest"
echo "wrote $n synthesized sentences + human recordings to $out (manifest.tsv)"
