"""Shared test set-up.

- One thread for small networks (measured faster on 2 cores).
- Every test session gets its own artifact cache (``$TORCHDH_CACHE``), so tests never read
  or write a user's cached datasets and surrogates; tests in one session share it, so a
  small dataset is simulated once.
"""

import os
import tempfile

import torch

torch.set_num_threads(1)

if "TORCHDH_TEST_KEEP_CACHE" not in os.environ:
    os.environ["TORCHDH_CACHE"] = tempfile.mkdtemp(prefix="torchdh-test-cache-")

from tests.test_deploy_store import postgres_server  # noqa: E402, F401  (a PostgreSQL server for any test module)
