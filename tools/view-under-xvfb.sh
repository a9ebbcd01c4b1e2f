#!/usr/bin/env bash
# A real `avis view` window under Xvfb, turned by a mouse drag (xdotool),
# closed with Escape; prints the [camera] the view exported at the close
# and checks that the drag turned it (left and down, as documented).
# Usage: tools/view-under-xvfb.sh [path/to/avis]   (needs Xvfb and xdotool:
# apt-get install xvfb xdotool). The test `view_under_xvfb_turns_with_a_drag`
# runs it.
set -euo pipefail
avis="${1:-avis}"
work="$(mktemp -d)"
xvfb=""
view=""
cleanup() {
    [ -n "$view" ] && kill "$view" 2>/dev/null || true
    [ -n "$xvfb" ] && kill "$xvfb" 2>/dev/null || true
    rm -rf "$work"
}
trap cleanup EXIT
# Xvfb picks a free display itself and writes its number to fd 3 once it
# accepts connections (-displayfd), so neither a display left by another
# server nor a slow start under load can race the view.
Xvfb -displayfd 3 -screen 0 1280x800x24 -nolisten tcp 3>"$work/display" >"$work/xvfb.log" 2>&1 &
xvfb=$!
for _ in $(seq 600); do
    [ -s "$work/display" ] && break
    kill -0 "$xvfb" 2>/dev/null || break
    sleep 0.1
done
if [ ! -s "$work/display" ]; then
    echo "view-under-xvfb: Xvfb did not start" >&2
    cat "$work/xvfb.log" >&2
    exit 1
fi
export DISPLAY=":$(tr -d '[:space:]' <"$work/display")"
ready=""
for _ in $(seq 300); do
    xdotool getmouselocation >/dev/null 2>&1 && { ready=1; break; }
    sleep 0.1
done
if [ -z "$ready" ]; then
    echo "view-under-xvfb: Xvfb on $DISPLAY does not answer" >&2
    cat "$work/xvfb.log" >&2
    exit 1
fi
"$avis" view --quality draft --backend cpu >"$work/camera.toml" 2>"$work/view.err" &
view=$!
window=""
for _ in $(seq 600); do
    window="$(xdotool search --name 'avis view' 2>/dev/null | head -1 || true)"
    [ -n "$window" ] && break
    kill -0 "$view" 2>/dev/null || break
    sleep 0.1
done
if [ -z "$window" ]; then
    echo "view-under-xvfb: no window appeared" >&2
    cat "$work/view.err" >&2
    exit 1
fi
sleep 1
# Left drag: 200 points right, 80 up, from inside the image area.
xdotool mousemove --window "$window" 300 300
sleep 0.2
xdotool mousedown 1
for _ in $(seq 20); do
    xdotool mousemove_relative -- 10 -4
    sleep 0.03
done
xdotool mouseup 1
sleep 1
# Keys go to the focused window (XTEST), as a user's would.
xdotool windowfocus "$window" 2>/dev/null || true
xdotool key Escape
for _ in $(seq 300); do kill -0 "$view" 2>/dev/null || break; sleep 0.1; done
if kill -0 "$view" 2>/dev/null; then
    echo "view-under-xvfb: Escape did not close the window" >&2
    exit 1
fi
wait "$view"
view=""
cat "$work/camera.toml"
# The default scene's camera is at (0, 2.2, 5.5) looking at (0, 0.5, 0): a
# drag right swings the eye to −x, a drag up lowers it.
awk -F'[][,]' '/^origin/ { x = $2 + 0; y = $3 + 0; found = 1 }
    END { if (!found) { print "view-under-xvfb: no [camera] printed" > "/dev/stderr"; exit 1 }
          if (!(x < -1.0 && y < 2.2)) { print "view-under-xvfb: the drag did not turn the camera (origin x " x ", y " y ")" > "/dev/stderr"; exit 1 } }' \
    "$work/camera.toml"
