"""On a CUDA machine every torch stage trains on the GPU by default, as well as on the CPU.

Skipped where torch sees no CUDA device (this project's CI machine); run on the device
machine with ``python -m pytest -q tests/test_cuda.py``.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch

from vcs.irep import discover
from vcs.maps.figure6 import figure6
from vcs.world import demo_scene, sample

pytestmark = pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA device")


@pytest.fixture(scope="module")
def arm3():
    return sample(demo_scene("arm3", obstacles=False), 2000, seed=0, progress=False)


def test_discover_trains_the_maps_and_the_picture_model_on_the_gpu_by_default(arm3):
    on_gpu = discover(arm3.images, arm3.q, progress=False, picture_model="always")
    on_cpu = discover(arm3.images, arm3.q, progress=False, picture_model="always", device="cpu")
    assert on_gpu.forward_map.device_.startswith("cuda")
    assert on_gpu.inverse_map.device_.startswith("cuda")
    assert on_gpu.picture_model is not None and on_gpu.picture_model.map_.device_.startswith("cuda")
    assert on_cpu.inverse_map.device_ == "cpu"
    # The same nets and budget: held-out errors of one order on either device.
    gpu, cpu = on_gpu.inverse_map.validation_rmse_, on_cpu.inverse_map.validation_rmse_
    assert np.all(gpu < 2 * cpu + 1e-3), (gpu, cpu)


def test_figure6_on_the_gpu_learns_from_the_vcs_better_than_from_pictures(arm3):
    irep = discover(arm3.images, arm3.q, progress=False, picture_model="never")
    result = figure6(arm3.images, arm3.q, irep.v, epochs=30, batch_sizes=(128,), random_state=0)
    assert result.ratio > 3
