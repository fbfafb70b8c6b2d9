"""The student's simplified PointNet (paper appendix C; public code `common/module.py`).

Each point enters as [cloud mean, point − mean] (6 channels), so the features see where the object is and its
shape about its centre. Two 1×1 convolutions (6 → 128 → 256) act on every point alike; the first half of the
channels is max-pooled, the second half average-pooled (both symmetric, so the output ignores point order);
two linear layers map the 256 pooled features to the 128-d embedding.
"""

from __future__ import annotations

import torch
from torch import Tensor, nn

EMBEDDING_SIZE = 128


class PointNet(nn.Module):
    def __init__(self, channels: tuple[int, int] = (128, 256), embedding_size: int = EMBEDDING_SIZE):
        super().__init__()
        first, second = channels
        if second % 2:
            raise ValueError(f"the second convolution's width must be even (half max-, half mean-pooled), got {second}")
        self.convs = nn.Sequential(nn.Conv1d(6, first, 1), nn.ReLU(), nn.Conv1d(first, second, 1), nn.ReLU())
        self.head = nn.Sequential(nn.Linear(second, second), nn.ReLU(), nn.Linear(second, embedding_size), nn.ReLU())
        self.output_size = embedding_size

    def forward(self, points: Tensor) -> Tensor:
        """(batch, P, 3) -> (batch, embedding_size)."""
        mean = points.mean(dim=1, keepdim=True)
        features = self.convs(torch.cat([mean.expand_as(points), points - mean], dim=-1).transpose(1, 2))
        maxed, averaged = features.chunk(2, dim=1)
        return self.head(torch.cat([maxed.amax(dim=2), averaged.mean(dim=2)], dim=1))
