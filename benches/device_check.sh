#!/usr/bin/env bash
# The GPU check of issue 21, for a lent CUDA machine (the `run` tool's device): the CUDA
# tests, then discover's bench at N = 4000 with the maps on the GPU (the default there) and
# on the CPU of the same machine. Needs the built core (carry python/vcs/_core*.so) and torch
# with CUDA on that machine. Writes the bench's JSON under $OUT (default bench-results).
set -euo pipefail
cd "$(dirname "$0")/.."
out="${OUT:-bench-results}"
export PYTHONPATH=python
python3 -c "import torch; print('torch', torch.__version__, 'cuda', torch.cuda.is_available())"
python3 -m pytest -q -p no:cacheprovider tests/test_cuda.py
python3 benches/discover.py --n 4000 --sklearn-max 0 --out "$out/gpu"
python3 benches/discover.py --n 4000 --sklearn-max 0 --device cpu --out "$out/cpu"
