#!/usr/bin/env bash
# Create the bench-only virtual environment with the peer DMP libraries.
#
# The peers (pydmps, movement_primitives) are NOT runtime dependencies of
# excavator_dmp_planner; they live in their own venv so that the planner
# itself keeps depending on numpy only.
#
# Usage: bench/setup_bench_venv.sh [PYTHON]   (default PYTHON: python3)
set -euo pipefail

ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
VENV="${ROOT}/.venv-bench"
PYTHON="${1:-python3}"

"${PYTHON}" -m venv "${VENV}"
PIP="${VENV}/bin/pip"
"${PIP}" install --quiet --upgrade pip
# numpy and Cython first: movement_primitives' setup.py only builds its
# Cython step functions (dmp_fast) when both import at build time.
"${PIP}" install --quiet numpy==NUMPY_V cython==CYTHON_V scipy==SCIPY_V
"${PIP}" install --quiet pytransform3d==PT3D_V pydmps==0.2
"${PIP}" install --quiet --no-build-isolation movement-primitives==0.9.1
"${VENV}/bin/python" - <<'PY'
import importlib.metadata as md
for name in ('numpy', 'scipy', 'cython', 'pytransform3d', 'pydmps',
             'movement_primitives'):
    print(f'{name}=={md.version(name)}')
try:
    from movement_primitives import dmp_fast  # noqa: F401
    print('movement_primitives Cython step: available')
except ImportError:
    print('movement_primitives Cython step: NOT available (pure Python RK4)')
PY
