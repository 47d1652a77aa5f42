#!/usr/bin/env bash
# Look at a study report as a person does: render report.html in headless Chromium and save a
# screenshot. Usage: scripts/screenshot_report.sh [OUT_DIR] [SHOT.png]
# Needs Debian's chromium (apt-get install chromium); the report itself needs no network.
set -euo pipefail
out="${1:-twintune-out}"
shot="${2:-$out/report-screenshot.png}"
[ -f "$out/report.html" ] || { echo "no $out/report.html: run 'twintune compare --out $out' first" >&2; exit 2; }
profile="$(mktemp -d)"
trap 'rm -rf "$profile"' EXIT
chromium --headless --no-sandbox --disable-gpu --disable-quic --no-first-run \
  --disable-background-networking --disable-component-update --disable-sync \
  --user-data-dir="$profile" --window-size=1280,2400 \
  --screenshot="$shot" "file://$(realpath "$out/report.html")" 2>/dev/null
echo "screenshot written to $shot"
