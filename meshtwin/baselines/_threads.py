"""torch's CPU thread count set for a block and restored after it (the end-to-end network and
the position MLP: neither may leave the process's torch settings changed)."""

from __future__ import annotations

__all__ = ["TorchThreads"]


class TorchThreads:
    """Set torch's CPU thread count for a block, then restore it."""

    def __init__(self, torch, n: int):
        self.torch, self.n = torch, n

    def __enter__(self):
        self.old = self.torch.get_num_threads()
        self.torch.set_num_threads(self.n)

    def __exit__(self, *exc):
        self.torch.set_num_threads(self.old)
