#!/usr/bin/env bash
# Makes docs/figures/rerun.png: the demo logged with `--rerun`, opened in
# Rerun's web viewer in headless Chromium (SwiftShader WebGL) and
# screenshot by Playwright. No display or GPU needed; the native viewer
# draws nothing under Xvfb with Mesa's software Vulkan, and refuses
# Mesa's software GL (no R32Float render target).
#
# Needs: Debian's chromium (`apt-get install chromium`), node with npm,
# and Python 3. Installs the Rerun SDK into target/rerunvenv (as
# .ci/test-rerun does) and playwright-core into target/rerun-screenshot.
# Takes ~15 minutes from a cold build (the rerun feature adds ~400 crates).
set -euo pipefail
cd "$(dirname "$0")/../.."
out=${1:-docs/figures/rerun.png}
work=target/rerun-screenshot
venv=target/rerunvenv
mkdir -p "$work"
[ -x "$venv/bin/python" ] || python3 -m venv "$venv"
"$venv/bin/python" -m pip install --quiet --disable-pip-version-check 'rerun-sdk==0.36.3'
[ -d "$work/node_modules/playwright-core" ] ||
  npm install --silent --prefix "$work" playwright-core@1.64
cargo build --release -p rewag --features rerun
rrd="$work/demo.rrd"
rm -f "$rrd"
target/release/rewag demo --out "$work/demo" --rerun "$rrd"

port=9090
"$venv/bin/rerun" --serve-web --web-viewer-port "$port" "$rrd" >"$work/viewer.log" 2>&1 &
viewer=$!
trap 'kill $viewer 2>/dev/null || true' EXIT
up=
for _ in $(seq 50); do
  curl -sf "http://127.0.0.1:$port" >/dev/null && up=1 && break
  sleep 0.2
done
if [ -z "$up" ]; then
  echo "the Rerun web viewer did not answer on port $port within 10 s; its log:" >&2
  cat "$work/viewer.log" >&2
  exit 1
fi
url="http://127.0.0.1:$port/?url=rerun%2Bhttp%3A%2F%2F127.0.0.1%3A9876%2Fproxy&renderer=webgl"
NODE_PATH="$work/node_modules" node tools/rerun-screenshot/shot.js "$url" "$out"
echo "wrote $out"
