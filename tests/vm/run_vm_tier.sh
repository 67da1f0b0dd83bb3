#!/usr/bin/env bash
# tests/vm/run_vm_tier.sh - the real-SocketCAN tier: boots the VM (hil/rig/vm/run.sh), which creates
# vcan0, and runs tests/vm there with this tree's venv python. Exits with the tests' status
# (124: VM timeout, 125: the VM could not run the tests).
#
#   tests/vm/run_vm_tier.sh [PYTEST ARGS...]
#   EHSS_PY=/path/to/venv/bin/python tests/vm/run_vm_tier.sh
#
# The generated C, the cffi modules, the native nodes and the native plants are built on the host
# first (Python in the VM runs about 17 times slower); the VM finds them in the same cache folder
# over 9p. pytest captures with --capture=sys: its default keeps the output in unlinked files,
# which cannot be truncated over 9p (hil/rig/vm/README.md, Pitfalls).
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/../.."
PY=${EHSS_PY:-.venv/bin/python}
[ -x "$PY" ] || { echo "vm tier: no python at $PY (run make venv, or set EHSS_PY)" >&2; exit 125; }
"$PY" -m ehss.hil.rig.prebuild examples/bench.toml examples/fast-0.5ms.toml examples/bench-cia408.toml
set +e
bash hil/rig/vm/run.sh -- "$PY" -m pytest -q --color=no -p no:cacheprovider --capture=sys tests/vm "$@"
rc=$?
set -e
echo "vm tier: exit status $rc"
exit $rc
