"""The student's simplified PointNet (paper appendix C; public code `common/module.py`).

Each point enters as [cloud mean, point − mean] (6 channels), so the features see where the object is and its
shape about its centre. Two 1×1 convolutions (6 → 128 → 256) act on every point alike; the first half of the
channels is max-pooled, the second half average-pooled (both symmetric, so the output ignores point order);
two linear layers map the 256 pooled features to the 128-d embedding.

On a CPU the per-point layers and the pooling run as one autograd function (`PointFeatures`) with its own backward:
the same function in fewer passes over the (batch, points, channels) tensors. The first convolution is computed as
W_b·p + (W_a − W_b)·mean (no 6-channel input is built), the second as two matrix products over all points, the
ReLU after the max (max commutes with ReLU), and the max half's gradient only at the arg-max points instead of
through a dense (batch, points, 128) product. About 1.8× faster forward and backward on one core (BENCHMARKS.md,
"Student loop throughput"). The parameters stay the two `Conv1d`s, so checkpoints keep their layout. On other
devices (CUDA) the layers run as written (`PointNet.pooled_features`, which the tests hold PointFeatures to).
"""

from __future__ import annotations

import torch
from torch import Tensor, nn

EMBEDDING_SIZE = 128


def _relu_backward(grad: Tensor, output: Tensor) -> Tensor:
    """grad where the ReLU's output is positive, else 0, in one pass (ReLU's own backward)."""
    return torch.ops.aten.threshold_backward(grad, output, 0.0)


class PointFeatures(torch.autograd.Function):
    """(B, P, 3) points -> (B, F2) pooled features: max over the points of ReLU(conv2) in the first F2/2 channels,
    their mean in the second half, with conv2 applied to ReLU(conv1([mean, point − mean]))."""

    @staticmethod
    def forward(ctx, points: Tensor, w1: Tensor, b1: Tensor, w2: Tensor, b2: Tensor, learning: bool) -> Tensor:
        """`learning`: whether a backward pass may follow (grad mode on); without it nothing is kept."""
        if ctx.needs_input_grad[0]:
            raise ValueError("PointFeatures has no gradient with respect to the points")
        batch, count, _ = points.shape
        half = w2.shape[0] // 2
        mean = points.mean(dim=1)
        shift = torch.addmm(b1, mean, (w1[:, :3] - w1[:, 3:]).t())  # (B, F1): the mean's share, per cloud
        hidden = (points.view(-1, 3) @ w1[:, 3:].t()).view(batch, count, -1).add_(shift[:, None]).clamp_min_(0.0)
        flat = hidden.view(batch * count, -1)
        maxed = torch.addmm(b2[:half], flat, w2[:half].t()).view(batch, count, half)
        # one arg-max point per cloud and channel: equal maxima are equal points, whose parameter gradients are the
        # same whichever of them takes the gradient
        peak, arg = maxed.max(dim=1) if learning else (maxed.amax(dim=1), None)
        averaged = torch.addmm(b2[half:], flat, w2[half:].t()).clamp_min_(0.0).view(batch, count, half)
        pooled = torch.cat([peak.clamp_min(0.0), averaged.mean(dim=1)], dim=1)
        if learning:
            ctx.save_for_backward(points, mean, hidden, averaged, arg, peak > 0, w2)
        return pooled

    @staticmethod
    def backward(ctx, grad: Tensor):
        points, mean, hidden, averaged, arg, peak_active, w2 = ctx.saved_tensors
        batch, count, width = hidden.shape
        half = w2.shape[0] // 2
        grad_peak = grad[:, :half] * peak_active  # (B, H): reaches only the arg-max point of each channel
        grad_mean = _relu_backward((grad[:, None, half:] / count).expand_as(averaged), averaged).view(-1, half)
        rows = (arg + count * torch.arange(batch, device=arg.device)[:, None]).view(-1)  # arg-max rows, (B·H,)
        flat = hidden.view(-1, width)
        at_peak = flat.index_select(0, rows).view(batch, half, width)
        grad_w2 = torch.cat([(grad_peak[..., None] * at_peak).sum(dim=0), grad_mean.t() @ flat])
        grad_b2 = torch.cat([grad_peak.sum(dim=0), grad_mean.sum(dim=0)])
        grad_hidden = grad_mean @ w2[half:]  # (B·P, F1)
        grad_hidden.index_add_(0, rows, (grad_peak[..., None] * w2[:half]).view(-1, width))
        grad_hidden = _relu_backward(grad_hidden, flat)
        grad_shift = grad_hidden.view(batch, count, width).sum(dim=1)  # (B, F1)
        grad_centred = grad_hidden.t() @ points.view(-1, 3)  # (F1, 3), before the shift's part
        grad_difference = grad_shift.t() @ mean  # (F1, 3): of W_a − W_b
        grad_w1 = torch.cat([grad_difference, grad_centred - grad_difference], dim=1)
        return None, grad_w1, grad_shift.sum(dim=0), grad_w2, grad_b2, None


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
        if points.device.type != "cpu":  # the plain graph: PointFeatures' scatter-add is not deterministic there
            return self.head(self.pooled_features(points))
        first, second = self.convs[0], self.convs[2]
        pooled = PointFeatures.apply(points.contiguous(), first.weight[..., 0], first.bias, second.weight[..., 0],
                                     second.bias, torch.is_grad_enabled())
        return self.head(pooled)

    def pooled_features(self, points: Tensor) -> Tensor:
        """(batch, P, 3) -> (batch, 256): the per-point layers and pooling as written (what PointFeatures computes)."""
        mean = points.mean(dim=1, keepdim=True)
        features = self.convs(torch.cat([mean.expand_as(points), points - mean], dim=-1).transpose(1, 2))
        maxed, averaged = features.chunk(2, dim=1)
        return torch.cat([maxed.amax(dim=2), averaged.mean(dim=2)], dim=1)
