#!/usr/bin/env bash
# Before every release: the README's install, in a fresh venv with the pip that venv comes with, must
# finish within 5 minutes (pip's resolver must not backtrack), and what it installs must run.
#   experiments/check_install.sh [PYTHON [PIP_ARGS...]]
#     PYTHON    makes the venv (default: python3 on PATH); /usr/bin/python3 on Debian 12 brings pip 23.0.1
#     PIP_ARGS  what to install (default: the README's -e '.[test]'); e.g. `.` for the package alone
# Then, from an empty folder: import flexlab, and a 1-s paper run through the flexlab command.
# CHECK_INSTALL_LIMIT_S changes the limit; PIP_NO_CACHE_DIR=1 installs as on a machine that never ran pip.
# Needs the package index (network); the test suite never does.  Run from anywhere.
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
python=${1:-python3}
shift || true
[ $# -gt 0 ] || set -- -e '.[test]'
limit=${CHECK_INSTALL_LIMIT_S:-300}
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT

"$python" -m venv "$work/venv"
pip_version=$("$work/venv/bin/pip" --version | cut -d' ' -f1-2)
echo "check_install: $pip_version ($("$work/venv/bin/python" --version)), pip install $* (limit ${limit} s)"
start=$(date +%s)
status=0
(cd "$root" && timeout "$limit" "$work/venv/bin/pip" install "$@") > "$work/pip.log" 2>&1 || status=$?
took=$(( $(date +%s) - start ))
backtracked=$(grep -c "pip is looking at multiple versions" "$work/pip.log" || true)
if [ "$status" -ne 0 ]; then
  tail -n 20 "$work/pip.log"
  if [ "$status" -eq 124 ]; then
    echo "check_install: FAILED: pip install $* did not finish within ${limit} s with $pip_version" \
         "(the resolver backtracked $backtracked times: see the lines above)" >&2
  else
    echo "check_install: FAILED: pip install $* exited $status after ${took} s" >&2
  fi
  exit 1
fi
echo "check_install: installed in ${took} s (resolver backtracked $backtracked times)"

mkdir "$work/empty"
cd "$work/empty"
"$work/venv/bin/python" -c "import flexlab; print('check_install: import flexlab ->', flexlab.__file__)"
start=$(date +%s)
"$work/venv/bin/flexlab" +experiment=paper sim.T=1 metrics.final_window_s=0.5 run.figures=false \
  "hydra.run.dir=$work/empty/run"
test -f "$work/empty/run/provenance.json"
echo "check_install: OK ($pip_version: ${took} s to install; the 1-s paper run took $(( $(date +%s) - start )) s)"
