#!/usr/bin/env bash
# The live 3D view in a real browser: Debian's Chromium (headless, WebGL2 on SwiftShader) driven
# by playwright-core (the packages of tests/webxr), against `unibidex sim --realtime --view`.
set -euo pipefail
cd "$(dirname "$0")/../.."
root=$(pwd)

if [[ ! -x /usr/bin/chromium ]]; then
  export DEBIAN_FRONTEND=noninteractive
  apt-get update -qq
  apt-get install -y -qq --no-install-recommends chromium >/dev/null
fi
if ! command -v node >/dev/null || ! command -v npm >/dev/null; then
  export DEBIAN_FRONTEND=noninteractive
  apt-get update -qq
  apt-get install -y -qq --no-install-recommends nodejs npm >/dev/null
fi

bin="${UNIBIDEX_BIN:-$root/target/debug/unibidex}"
if [[ ! -x "$bin" ]]; then
  cargo build -p unibidex-cli
fi

(cd tests/webxr && npm ci --no-audit --no-fund --loglevel=error)
UNIBIDEX_BIN="$bin" timeout 120 node tests/view/view.mjs
