"""Shared test set-up: one thread for small networks (measured faster on 2 cores)."""

import torch

torch.set_num_threads(1)
