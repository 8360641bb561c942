#!/usr/bin/env bash
# Sets up FovVideoVDP 1.2.2 (the foveated judge of tools/fovvdp.py and tools/jod_sweep.py)
# on the CPU, from Debian's and PyPI's packages only: PyPI's PyTorch wheels pull in CUDA's
# libraries (gigabytes), Debian's python3-torch is a CPU build. pyfvvdp is installed
# without its declared dependencies, which would pull that wheel in again, and numpy is
# kept below 2 for the ABI Debian's torch was built against.
#
#     sudo bash tools/setup_fovvdp.sh [VENV]     (default VENV: /tmp/fvenv)
#     VENV/bin/python tools/fovvdp.py --video 24 REF_DIR FIX_X FIX_Y DIR...
set -euo pipefail
venv=${1:-/tmp/fvenv}
apt-get install -y --no-install-recommends python3-torch python3-venv
/usr/bin/python3 -m venv --system-site-packages "$venv"
"$venv/bin/pip" install --quiet "numpy<2" "scipy<1.14" ffmpeg-python imageio openexr
"$venv/bin/pip" install --quiet --no-deps pyfvvdp==1.2.2
"$venv/bin/python" -c "import pyfvvdp, torch; print('FovVideoVDP ready, torch', torch.__version__)"
