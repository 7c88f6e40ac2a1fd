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
            parameters = [parameter for parameter in group["params"] if parameter.grad is not None]
            if parameters:
                self._update(group, parameters)
        return loss

    def _update(self, group: dict, parameters: list[torch.Tensor]) -> None:
        """One step for a group's parameters, as multi-tensor (`_foreach`, what torch.optim's own
        optimizers use) operations: a per-tensor loop of small ops cost about 15 % of a training
        step on a 2-core CPU."""
        gradients = [parameter.grad for parameter in parameters]
        if any(gradient.is_sparse for gradient in gradients):
            raise RuntimeError("Lamb does not support sparse gradients")
        states = [self.state[parameter] for parameter in parameters]
        for parameter, state in zip(parameters, states):
            if not state:
                # step as a float tensor: stays in the state dict through weights_only loading.
                state["step"] = torch.zeros((), dtype=torch.float64)
                state["exp_avg"] = torch.zeros_like(parameter, memory_format=torch.preserve_format)
                state["exp_avg_sq"] = torch.zeros_like(parameter, memory_format=torch.preserve_format)
        beta1, beta2 = group["betas"]
        steps = [state["step"] for state in states]
        torch._foreach_add_(steps, 1)
        exp_avgs = [state["exp_avg"] for state in states]
        exp_avg_sqs = [state["exp_avg_sq"] for state in states]
        torch._foreach_mul_(exp_avgs, beta1)
        torch._foreach_add_(exp_avgs, gradients, alpha=1 - beta1)
        torch._foreach_mul_(exp_avg_sqs, beta2)
        torch._foreach_addcmul_(exp_avg_sqs, gradients, gradients, value=1 - beta2)
        counts = [float(step) for step in steps]
        corrected_avgs = torch._foreach_div(exp_avgs, [1 - beta1**count for count in counts])
        denominators = torch._foreach_sqrt(torch._foreach_div(exp_avg_sqs, [1 - beta2**count for count in counts]))
        torch._foreach_add_(denominators, group["eps"])
        updates = torch._foreach_div(corrected_avgs, denominators)
        if group["weight_decay"]:
            torch._foreach_add_(updates, torch._foreach_mul(parameters, group["weight_decay"]))
        weight_norms = torch.stack(torch._foreach_norm(parameters)).clamp(max=group["max_trust_norm"])
        update_norms = torch.stack(torch._foreach_norm(updates))
        trusts = torch.where((weight_norms > 0) & (update_norms > 0), weight_norms / update_norms,
                             torch.ones_like(weight_norms))
        torch._foreach_mul_(updates, list(trusts.unbind()))
        torch._foreach_add_(parameters, updates, alpha=-group["lr"])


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
