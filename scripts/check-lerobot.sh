#!/usr/bin/env bash
# Reads a `unibidex sim --record` dataset with the real LeRobot library (tests/lerobot): creates
# (once) a Python 3.12 venv at .venv-lerobot with lerobot[dataset] (torch, torchcodec, PyAV;
# about 6 GB from PyPI), then runs pytest on tests/lerobot.
#
# Environment: LEROBOT_VENV (default: .venv-lerobot in the repository root), LEROBOT_PYTHON
# (the Python 3.12 to create it with), UNIBIDEX_BIN (default: target/debug/unibidex, built if
# missing). Extra arguments go to pytest.
set -euo pipefail
cd "$(dirname "$0")/.."
root=$(pwd)
venv="${LEROBOT_VENV:-$root/.venv-lerobot}"
spec=(lerobot[dataset]==0.7.1 pytest mcap)

find_python() {
  if [[ -n "${LEROBOT_PYTHON:-}" ]]; then
    echo "$LEROBOT_PYTHON"
    return
  fi
  local p
  # pyenv's 3.12 builds, newest first, then python3.12 on PATH.
  for p in $(ls -d "${PYENV_ROOT:-$HOME/.pyenv}"/versions/3.12*/bin/python 2>/dev/null | sort -rV); do
    if [[ -x "$p" ]]; then
      echo "$p"
      return
    fi
  done
  command -v python3.12 || true
}

stamp="$venv/.unibidex-installed"
if [[ ! -x "$venv/bin/python" ]] || [[ "$(cat "$stamp" 2>/dev/null)" != "${spec[*]}" ]]; then
  if [[ ! -x "$venv/bin/python" ]]; then
    py=$(find_python)
    if [[ -z "$py" ]] || ! "$py" -c 'import sys; assert sys.version_info[:2] == (3, 12)' 2>/dev/null; then
      echo "error: LeRobot 0.7.1 needs Python 3.12: none found (looked in ${PYENV_ROOT:-$HOME/.pyenv}/versions/3.12*/bin/python and for python3.12 on PATH; set LEROBOT_PYTHON)" >&2
      exit 1
    fi
    echo "creating $venv with $py ($("$py" --version))"
    "$py" -m venv "$venv"
  fi
  start=$(date +%s)
  "$venv/bin/python" -m pip install --quiet --disable-pip-version-check --upgrade pip
  "$venv/bin/python" -m pip install --quiet --disable-pip-version-check "${spec[@]}"
  echo "${spec[*]}" > "$stamp"
  echo "installed ${spec[*]} in $(( $(date +%s) - start )) s ($(du -sh "$venv" | cut -f1) in $venv)"
else
  echo "using $venv (${spec[*]} installed)"
fi

bin="${UNIBIDEX_BIN:-$root/target/debug/unibidex}"
if [[ ! -x "$bin" ]]; then
  cargo build -p unibidex-cli
fi
command -v ffmpeg >/dev/null || { echo "error: ffmpeg is not installed (apt-get install ffmpeg)" >&2; exit 1; }

export UNIBIDEX_BIN="$bin" HF_HUB_OFFLINE=1 HF_DATASETS_OFFLINE=1
start=$(date +%s)
"$venv/bin/python" -m pytest -q tests/lerobot "$@"
echo "tests/lerobot: $(( $(date +%s) - start )) s"
