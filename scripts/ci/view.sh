#!/usr/bin/env bash
# The live 3D view in a real browser: Debian's Chromium (headless, WebGL2 on SwiftShader) driven
# by playwright-core (the packages of tests/webxr), against `unibidex sim --realtime --view`, then
# against `unibidex view LOG.mcap` on a recorded session (the timeline: scrub, play, pause).
set -euo pipefail
cd "$(dirname "$0")/../.."
source scripts/ci/setup-browser.sh
UNIBIDEX_BIN="$bin" timeout 120 node tests/view/view.mjs
UNIBIDEX_BIN="$bin" timeout 150 node tests/view/recording.mjs
