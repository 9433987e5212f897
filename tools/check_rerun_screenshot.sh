#!/usr/bin/env bash
# Looks at an export as a person would: `kokone export rerun` of RECORDING, opened in the rerun
# web viewer of the pinned rerun-sdk (`rerun --web-viewer --bind 127.0.0.1`), rendered by
# headless Chromium (SwiftShader WebGL, `&renderer=webgl`), a DevTools-protocol screenshot once
# the wasm has loaded and drawn. Fails if the viewer never finishes loading; the picture is
# written to OUT.png (docs/images/ holds the ones the README shows).
#   bash tools/check_rerun_screenshot.sh KOKONE_BINARY RECORDING.mcap OUT.png
set -euo pipefail
kokone=$1 recording=$2 out=$3
here="$(cd "$(dirname "$0")" && pwd)"
cli="$(python3 -c 'import site; print(site.getsitepackages()[0])')/rerun_sdk/rerun_cli/rerun"
[ -x "$cli" ] || { echo "check_rerun_screenshot: the rerun CLI of rerun-sdk is missing (tools/check_rrd.sh installs it)" >&2; exit 1; }
if [ ! -d "$here/foxglove/node_modules/ws" ]; then
  (cd "$here/foxglove" && npm ci --silent --no-audit --no-fund)
fi
scratch=$(mktemp -d)
trap 'kill $(jobs -p) 2>/dev/null || true; rm -rf "$scratch"' EXIT
"$kokone" export rerun "$recording" "$scratch/run.rrd" > /dev/null
free() { python3 -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1",0)); print(s.getsockname()[1])'; }
web=$(free) grpc=$(free)
"$cli" --web-viewer --bind 127.0.0.1 --web-viewer-port "$web" --port "$grpc" "$scratch/run.rrd" > "$scratch/viewer.log" 2>&1 &
for _ in $(seq 100); do
  curl -s -o /dev/null "http://127.0.0.1:$web/" && break
  sleep 0.1
done
url="http://127.0.0.1:$web/?url=rerun%2Bhttp%3A%2F%2F127.0.0.1%3A$grpc%2Fproxy&renderer=webgl"
node "$here/foxglove/screenshot.mjs" /usr/bin/chromium "$url" "$out" --width 1600 --height 1000 --settle-s "${KOKONE_SCREENSHOT_SETTLE_S:-8}" ${KOKONE_SCREENSHOT_WHEEL:+--wheel "$KOKONE_SCREENSHOT_WHEEL"}
size=$(stat -c %s "$out")
# The loading screen is a dark page of some 9 kB; a drawn viewer is far larger.
if [ "$size" -lt 60000 ]; then
  echo "check_rerun_screenshot: $out is $size bytes: the viewer drew nothing" >&2
  exit 1
fi
echo "rerun web viewer: $recording drawn, screenshot $out ($size bytes)"
