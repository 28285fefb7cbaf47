#!/usr/bin/env bash
# Create the bench-only virtual environment with the peer DMP libraries.
#
# The peers (pydmps, movement_primitives) are NOT runtime dependencies of
# excavator_dmp_planner; they live in their own venv so that the planner itself
# keeps depending on numpy only.  bench/bench_dmp.py runs in this venv.
#
# bench/bench_ik.py runs here too (ikpy, with pinocchio), and bench/bench_topp.py (toppra).
# Usage: bench/setup_bench_venv.sh [PYTHON]   (default PYTHON: python3, >= 3.9)
set -euo pipefail

ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
VENV="${ROOT}/.venv-bench"
PYTHON="${1:-python3}"

"${PYTHON}" -m venv "${VENV}"
PIP="${VENV}/bin/pip"
"${PIP}" install --quiet --upgrade pip==26.3
# Build tools and numpy first: movement_primitives' setup.py builds its Cython
# step functions (movement_primitives.dmp_fast) only when Cython and numpy import
# at build time.  --no-build-isolation builds them against these pinned versions
# instead of whatever an isolated build environment would fetch.
"${PIP}" install --quiet setuptools==84.2.1 wheel==0.48.0 cython==3.3.2 numpy==2.4.6
"${PIP}" install --quiet scipy==1.17.1 pytransform3d==3.18.0 pydmps==0.2
"${PIP}" install --quiet --no-build-isolation movement-primitives==0.9.1
# The IK peer (bench/bench_ik.py), beside pinocchio so that both run in one interpreter.
"${PIP}" install --quiet pin==4.1.0 ikpy==3.4.2
# The time-optimal timing's peer (bench/bench_topp.py), and what the planner imports beside it
# (its bag reader: rosbags and PyYAML, at the versions of requirements.txt).
"${PIP}" install --quiet toppra==0.6.10 rosbags==0.11.9 PyYAML==6.0.4
"${VENV}/bin/python" - <<'PY'
import importlib.metadata as md
for name in ('numpy', 'scipy', 'cython', 'pytransform3d', 'pydmps',
             'movement_primitives', 'pin', 'ikpy', 'toppra'):
    print(f'{name}=={md.version(name)}')
try:
    from movement_primitives import dmp_fast  # noqa: F401
    print('movement_primitives Cython step: available')
except ImportError:
    print('movement_primitives Cython step: NOT available (pure Python RK4)')
PY
