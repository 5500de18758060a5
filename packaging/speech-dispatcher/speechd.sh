#!/bin/sh
# Starts or stops a private, headless speech-dispatcher whose audio goes to a raw file.
#
#   packaging/speech-dispatcher/speechd.sh start DIR   # prints the SPEECHD_ADDRESS to use
#   SPEECHD_ADDRESS=unix_socket:DIR/speechd.sock waymark ...
#   packaging/speech-dispatcher/speechd.sh stop DIR
#
# DIR (created) holds the config copy, the socket, the log, the pid and capture.raw
# (s16le mono 22 050 Hz; `sox -t raw -r 22050 -e signed -b 16 -c 1 capture.raw out.wav`).
# Needs the Debian packages speech-dispatcher and speech-dispatcher-espeak-ng.
set -eu
here=$(cd "$(dirname "$0")" && pwd)
cmd=${1:-}
dir=${2:-}
[ -n "$cmd" ] && [ -n "$dir" ] || { echo "usage: $0 start|stop DIR" >&2; exit 2; }

case "$cmd" in
start)
    mkdir -p "$dir/conf" "$dir/log"
    dir=$(cd "$dir" && pwd)
    cp -R "$here/speechd.conf" "$here/clients" "$here/modules" "$dir/conf/"
    sed "s|@CAPTURE@|$dir/capture.raw|" "$here/asoundrc" > "$dir/.asoundrc"
    : > "$dir/capture.raw"
    HOME=$dir XDG_RUNTIME_DIR=$dir setsid speech-dispatcher -s -t 0 -C "$dir/conf" \
        -L "$dir/log" -c unix_socket -S "$dir/speechd.sock" \
        > "$dir/log/stdout.log" 2>&1 < /dev/null &
    echo $! > "$dir/speechd.pid"
    i=0
    while [ ! -S "$dir/speechd.sock" ]; do
        i=$((i + 1))
        if [ $i -gt 100 ]; then
            echo "speech-dispatcher did not create $dir/speechd.sock; see $dir/log" >&2
            "$0" stop "$dir"
            exit 1
        fi
        sleep 0.1
    done
    echo "SPEECHD_ADDRESS=unix_socket:$dir/speechd.sock"
    ;;
stop)
    [ -f "$dir/speechd.pid" ] || exit 0
    pid=$(cat "$dir/speechd.pid")
    # setsid made the daemon a process-group leader: the group holds its modules too.
    kill -TERM "-$pid" 2>/dev/null || true
    i=0
    while kill -0 "$pid" 2>/dev/null && [ $i -lt 30 ]; do i=$((i + 1)); sleep 0.1; done
    kill -KILL "-$pid" 2>/dev/null || true
    rm -f "$dir/speechd.pid"
    ;;
*)
    echo "usage: $0 start|stop DIR" >&2
    exit 2
    ;;
esac
