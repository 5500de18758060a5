#!/usr/bin/env bash
# Checks a waymark .deb: the files it installs, its dependencies and conffiles, that its
# binary runs and accepts its own /etc/waymark/waymark.toml, and (where systemd-analyze
# exists) that systemd accepts its unit.
#
#   scripts/check-deb.sh PATH/waymark_VERSION_ARCH.deb
set -euo pipefail
deb="${1:?usage: scripts/check-deb.sh WAYMARK.deb}"
fail() { echo "check-deb: $*" >&2; exit 1; }
listing="$(dpkg-deb -c "$deb" | awk '{print $6}')"
for path in ./usr/bin/waymark ./usr/lib/waymark/libvosk.so ./etc/waymark/waymark.toml \
  ./etc/default/waymark ./usr/lib/systemd/system/waymark.service \
  ./lib/udev/rules.d/60-waymark.rules ./usr/share/waymark/alsa/asoundrc.rig \
  ./usr/share/waymark/rig-sim.toml ./usr/share/doc/waymark/RIG.md; do
  grep -qxF "$path" <<<"$listing" || fail "$deb lacks $path"
done
depends="$(dpkg-deb -f "$deb" Depends)"
for dep in libopencv-core406 libopencv-contrib406 liblapack3 libpocketsphinx3 pocketsphinx-en-us \
  libespeak-ng1 libasound2; do
  grep -qw "$dep" <<<"$depends" || fail "Depends lacks $dep: $depends"
done
dir="$(mktemp -d)"
trap 'rm -rf "$dir"' EXIT
dpkg-deb -e "$deb" "$dir/DEBIAN"
grep -qxF /etc/waymark/waymark.toml "$dir/DEBIAN/conffiles" || fail "waymark.toml is not a conffile"
dpkg-deb -x "$deb" "$dir/root"
readelf -d "$dir/root/usr/bin/waymark" | grep -q "/usr/lib/waymark" ||
  fail "the binary does not look for libvosk.so in /usr/lib/waymark"
# The packaged binary reads the packaged configuration (it finds libvosk.so in the package).
LD_LIBRARY_PATH="$dir/root/usr/lib/waymark" "$dir/root/usr/bin/waymark" \
  --config "$dir/root/etc/waymark/waymark.toml" config >/dev/null ||
  fail "the packaged binary refuses the packaged /etc/waymark/waymark.toml"
if command -v systemd-analyze >/dev/null 2>&1; then
  # The unit as installed, with its ExecStart pointing at the extracted binary.
  sed "s|/usr/bin/waymark|$dir/root/usr/bin/waymark|" \
    "$dir/root/usr/lib/systemd/system/waymark.service" >"$dir/waymark.service"
  out="$(systemd-analyze verify --man=no "$dir/waymark.service" 2>&1 || true)"
  if grep -v "is not executable\|Failed to prepare filesystem namespace" <<<"$out" | grep -q .; then
    fail "systemd-analyze verify: $out"
  fi
  echo "systemd-analyze verify: accepted"
else
  echo "systemd-analyze not found: the unit was not verified"
fi
echo "check-deb: $(basename "$deb") installs $(wc -l <<<"$listing") paths; Depends and conffiles as expected"
