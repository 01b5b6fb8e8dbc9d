#!/usr/bin/env bash
# Screenshots of the built book's pages with headless Chromium (Debian's `chromium`).
#   scripts/screenshot_book.sh [HTML_DIR] [OUT_DIR]
# defaults: _build/smoke/_build/html and _build/screenshots. One tall PNG per chapter.
# The browser has no network (every request goes to a closed local port): what renders
# is what the book serves itself, formulas included.
set -euo pipefail
html_dir="${1:-_build/smoke/_build/html}"
out_dir="${2:-_build/screenshots}"
browser="$(command -v chromium || command -v chromium-browser || true)"
if [[ -z "$browser" ]]; then
  echo "chromium not found (Debian: apt-get install chromium)" >&2
  exit 1
fi
mkdir -p "$out_dir"
profile="$(mktemp -d)"
trap 'rm -rf "$profile"' EXIT
for page in "$html_dir"/*.html; do
  name="$(basename "$page" .html)"
  [[ "$name" == genindex || "$name" == search ]] && continue
  "$browser" --headless --no-sandbox --disable-gpu --disable-quic --no-first-run \
    --disable-background-networking --disable-component-update --disable-sync \
    --proxy-server="http://127.0.0.1:9" --proxy-bypass-list="<-loopback>" \
    --user-data-dir="$profile" --hide-scrollbars --window-size=1280,6000 \
    --virtual-time-budget=5000 --screenshot="$out_dir/$name.png" "file://$(realpath "$page")" \
    >/dev/null 2>&1
  echo "$out_dir/$name.png"
done
