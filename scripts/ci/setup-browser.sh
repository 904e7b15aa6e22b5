#!/usr/bin/env bash
# Sourced by the browser tests (view.sh, webxr.sh) from the repository root: installs Debian's
# Chromium and Node.js where missing, builds the CLI unless UNIBIDEX_BIN names one, installs the
# playwright-core packages of tests/webxr, and sets `bin` to the unibidex binary.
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

bin="${UNIBIDEX_BIN:-$(pwd)/target/debug/unibidex}"
if [[ ! -x "$bin" ]]; then
  cargo build -p unibidex-cli
fi

(cd tests/webxr && npm ci --no-audit --no-fund --loglevel=error)
