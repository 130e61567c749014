"""The Warp device the device-generic tests run on.

CI and this repository's test command use the CPU. On a GPU machine,
``TURBSPH_TEST_DEVICE=cuda pytest tests/test_turbulence.py tests/test_poisson_disk.py
tests/test_kernels_neighbors.py`` runs the same known-answer checks on CUDA.
"""

import os

DEVICE = os.environ.get("TURBSPH_TEST_DEVICE", "cpu")
