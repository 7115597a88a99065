#!/usr/bin/env bash
# Takes a headless-Chromium screenshot of a report page, to check how it renders from disk (no
# server, no network).
#
#   scripts/screenshot_report.sh [PAGE] [OUT.png] [WIDTH] [HEIGHT]
#
# PAGE defaults to reports/group/index.html (run `pipeline run` first), OUT to
# reports/group/screenshot.png, the window to 1280 x 2400 px (the whole group page; use a larger
# HEIGHT for a subject page, about 9000). Needs Chromium: on Debian `apt-get install chromium`
# (or set CHROMIUM to its binary). The flags keep Chromium off the network: without them it
# tries Google's services at start-up, which a closed machine refuses.
set -euo pipefail
cd "$(dirname "$0")/.."
page="${1:-reports/group/index.html}"
out="${2:-reports/group/screenshot.png}"
width="${3:-1280}"
height="${4:-2400}"
chromium="${CHROMIUM:-$(command -v chromium || command -v chromium-browser || command -v google-chrome || true)}"
if [ -z "$chromium" ]; then
    echo "error: no Chromium found; install it (Debian: apt-get install chromium) or set CHROMIUM" >&2
    exit 2
fi
if [ ! -f "$page" ]; then
    echo "error: $page does not exist; run \`cargo run --release -- run\` first" >&2
    exit 2
fi
profile="$(mktemp -d)"
trap 'rm -rf "$profile"' EXIT
"$chromium" --headless --no-sandbox --disable-gpu --disable-quic --no-first-run \
    --disable-background-networking --disable-component-update --disable-sync \
    --user-data-dir="$profile" --hide-scrollbars --window-size="$width,$height" \
    --screenshot="$(realpath -m "$out")" "file://$(realpath "$page")" 2>/dev/null
echo "wrote $out ($width x $height) of $page"
