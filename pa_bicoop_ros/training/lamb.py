"""LAMB (You et al., "Large Batch Optimization for Deep Learning", 2019), the paper's optimizer.

Per parameter tensor w with gradient g at step t:
    m = b1 m + (1 - b1) g,  v = b2 v + (1 - b2) g^2          Adam moments
    r = (m / (1 - b1^t)) / (sqrt(v / (1 - b2^t)) + eps)      bias-corrected Adam direction
    u = r + weight_decay * w                                 decoupled weight decay
    trust = phi(||w||) / ||u||, phi(z) = min(z, max_trust_norm); 1 when ||w|| or ||u|| is 0
    w = w - lr * trust * u
The layer-wise trust ratio is what lets one lr serve layers of very different scales at large batch.
"""

from __future__ import annotations

from collections.abc import Iterable

import torch


class Lamb(torch.optim.Optimizer):
    def __init__(
        self,
        params: Iterable[torch.Tensor] | Iterable[dict],
        lr: float = 1e-3,
        betas: tuple[float, float] = (0.9, 0.999),
        eps: float = 1e-6,
        weight_decay: float = 0.0,
        max_trust_norm: float = 10.0,
    ) -> None:
        if not lr >= 0.0:
            raise ValueError(f"lr must be >= 0, got {lr}")
        if not (0.0 <= betas[0] < 1.0 and 0.0 <= betas[1] < 1.0):
            raise ValueError(f"betas must lie in [0, 1), got {betas}")
        if not eps > 0.0:
            raise ValueError(f"eps must be positive, got {eps}")
        if not weight_decay >= 0.0:
            raise ValueError(f"weight_decay must be >= 0, got {weight_decay}")
        if not max_trust_norm > 0.0:
            raise ValueError(f"max_trust_norm must be positive, got {max_trust_norm}")
        defaults = dict(
            lr=lr, betas=tuple(betas), eps=eps, weight_decay=weight_decay, max_trust_norm=max_trust_norm
        )
        super().__init__(params, defaults)

    @torch.no_grad()
    def step(self, closure=None):  # type: ignore[override]
        loss = None
        if closure is not None:
            with torch.enable_grad():
                loss = closure()
        for group in self.param_groups:
            beta1, beta2 = group["betas"]
            for parameter in group["params"]:
                if parameter.grad is None:
                    continue
                gradient = parameter.grad
                if gradient.is_sparse:
                    raise RuntimeError("Lamb does not support sparse gradients")
                state = self.state[parameter]
                if not state:
                    # step as a float tensor: stays in the state dict through weights_only loading.
                    state["step"] = torch.zeros((), dtype=torch.float64)
                    state["exp_avg"] = torch.zeros_like(parameter, memory_format=torch.preserve_format)
                    state["exp_avg_sq"] = torch.zeros_like(parameter, memory_format=torch.preserve_format)
                state["step"] += 1
                step = float(state["step"])
                exp_avg, exp_avg_sq = state["exp_avg"], state["exp_avg_sq"]
                exp_avg.mul_(beta1).add_(gradient, alpha=1 - beta1)
                exp_avg_sq.mul_(beta2).addcmul_(gradient, gradient, value=1 - beta2)
                corrected_avg = exp_avg / (1 - beta1**step)
                corrected_sq = exp_avg_sq / (1 - beta2**step)
                update = corrected_avg / (corrected_sq.sqrt() + group["eps"])
                if group["weight_decay"]:
                    update = update + group["weight_decay"] * parameter
                weight_norm = torch.linalg.vector_norm(parameter).clamp(max=group["max_trust_norm"])
                update_norm = torch.linalg.vector_norm(update)
                trust = torch.where(
                    (weight_norm > 0) & (update_norm > 0),
                    weight_norm / update_norm,
                    torch.ones_like(weight_norm),
                )
                parameter.add_(update * trust, alpha=-group["lr"])
        return loss


def lamb_parameter_groups(model: torch.nn.Module, weight_decay: float) -> list[dict]:
    """Weight decay on matrices and kernels only: biases, norm gains and 1-D embeddings are left alone,
    as is usual for transformers (decaying a LayerNorm gain towards 0 only hurts)."""
    decayed, plain = [], []
    for parameter in model.parameters():
        if parameter.requires_grad:
            (decayed if parameter.ndim >= 2 else plain).append(parameter)
    return [
        {"params": decayed, "weight_decay": weight_decay},
        {"params": plain, "weight_decay": 0.0},
    ]
