#!/usr/bin/env bash
# Optional peer benchmark (not part of scripts/test or CI): times the unibidex control step
# (`unibidex bench --json`) and comparable IK steps of placo and mink (scripts/bench/peers.py)
# in one invocation on this machine, then prints one Markdown table.
#
# Usage: bash scripts/bench/peers.sh [RUNS]     (RUNS: repetitions of the pair, default 1)
# Environment: CARGO_TARGET_DIR (default: target), PEERS_VENV (default: .venv-peers),
#              PEERS_STEPS (timed steps per peer case, default 5000), PYTHON (default: python3),
#              PEERS_REQUIREMENTS (default: scripts/bench/requirements-peers.txt),
#              PEERS_OUT (a folder to keep each run's JSON results in; default: a temporary one).
set -euo pipefail
cd "$(dirname "$0")/../.."
root=$(pwd)
runs=${1:-1}
venv=${PEERS_VENV:-$root/.venv-peers}
target=${CARGO_TARGET_DIR:-target}
steps=${PEERS_STEPS:-5000}
req=${PEERS_REQUIREMENTS:-scripts/bench/requirements-peers.txt}
say() { printf '==> %s\n' "$*" >&2; }

if [[ ! -x "$venv/bin/python" ]]; then
  say "creating $venv"
  if ! "${PYTHON:-python3}" -m venv "$venv"; then
    echo "peers.sh: could not create the venv $venv (is python3-venv installed?)" >&2
    exit 2
  fi
fi
if ! "$venv/bin/python" -m pip install --quiet --disable-pip-version-check -r "$req"; then
  echo "peers.sh: could not install the peers listed in $req into $venv" >&2
  echo "peers.sh: (these pins are known to install as wheels on Linux x86_64 with CPython 3.11;" >&2
  echo "peers.sh:  another Python may need other pins, or set PYTHON=python3.11)" >&2
  exit 2
fi
if ! "$venv/bin/python" -c "import placo, mink, mujoco, daqp" 2>/dev/null; then
  echo "peers.sh: the peers are installed in $venv but do not import:" >&2
  "$venv/bin/python" -c "import placo, mink, mujoco, daqp" >&2 || true
  exit 2
fi

say "cargo build --release -p unibidex-cli (CARGO_TARGET_DIR=$target)"
CARGO_TARGET_DIR=$target cargo build --release --quiet -p unibidex-cli
bin=$target/release/unibidex
[[ $bin = /* ]] || bin=$root/$bin

if [[ -n ${PEERS_OUT:-} ]]; then
  out=$PEERS_OUT
  mkdir -p "$out"
  rm -f "$out"/unibidex-*.json "$out"/peers-*.json
else
  out=$(mktemp -d)
  trap 'rm -rf "$out"' EXIT
fi
load_before=$(cut -d' ' -f1-3 /proc/loadavg)
for ((i = 1; i <= runs; i++)); do
  say "run $i/$runs: unibidex bench --json"
  "$bin" bench --json > "$out/unibidex-$i.json"
  say "run $i/$runs: peers.py bench --json"
  UNIBIDEX_BIN=$bin "$venv/bin/python" scripts/bench/peers.py bench --json --steps "$steps" \
    > "$out/peers-$i.json"
done
load_after=$(cut -d' ' -f1-3 /proc/loadavg)

cpu=$(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2- | sed 's/^ *//')
echo
echo "Peer benchmark, $(date -u '+%Y-%m-%d %H:%M UTC'), $(nproc) cores ($cpu), load average" \
  "$load_before before, $load_after after; one step, in-process, same run:"
echo
"$venv/bin/python" scripts/bench/peers.py table \
  --unibidex "$out"/unibidex-*.json --peers "$out"/peers-*.json
