"""Shared runners for the accuracy cases, used by tests/test_validation.py.

The runners live in :mod:`turbsph.pipelines.validation`, so that the accuracy benchmark
(``turbsph bench accuracy``) and the tests run the same code; this module
re-exports them under the names the tests use.
"""

from __future__ import annotations

from turbsph.pipelines.validation import (  # noqa: F401
    VALIDATION,
    load_surge_front,
    load_tgv3d_reference,
    poiseuille_overrides,
    poiseuille_profile,
    run_hydrostatic,
    run_poiseuille,
    run_surge_front,
    run_taylor_green,
    run_taylor_green_3d,
    taylor_green_3d_overrides,
    taylor_green_3d_velocity,
)
