#!/usr/bin/env bash
# The ROS-free core (camera model, triangulation, SORT, synchronisation,
# identities, smoothing, fusion) against numpy 1.26, the numpy of Ubuntu
# 24.04's apt Jazzy, in a venv of its own (.venv-numpy1): the main venv's ROS
# wheels are built against numpy 2 and cannot run this.
set -euo pipefail
cd "$(dirname "$0")/.."
VENV=.venv-numpy1
if [ ! -x "$VENV/bin/python" ]; then
  PY=$(command -v pyenv >/dev/null 2>&1 && echo "$(pyenv root)/versions/3.12.1/bin/python3.12" || command -v python3.12)
  "$PY" -m venv "$VENV"
  # Versions of Ubuntu 24.04's python3-numpy, -scipy and -opencv generation, and a
  # numba that supports numpy 1.26 on Python 3.12.
  "$VENV/bin/python" -m pip install -q --disable-pip-version-check \
    numpy==1.26.4 scipy==1.13.1 filterpy==1.4.5 opencv-python-headless==4.10.0.84 \
    pyyaml==6.0.2 pytest==8.3.4 hypothesis==6.122.3 numba==0.60.0
fi
PYTHONPATH=$PWD "$VENV/bin/python" -m pytest -q -p no:cacheprovider \
  test/test_sort_core.py test/test_sync.py test/test_smoothing.py test/test_frame_queue.py \
  test/test_identity.py test/test_skeleton.py test/test_fusion_core.py test/test_head.py \
  test/test_triangulation.py test/test_triangulation_properties.py test/test_calibration_camera.py "$@"
