"""Linear warm-up then cosine decay, as a factor of the base lr (for torch.optim.lr_scheduler.LambdaLR).

Iteration i (0-based, the step about to be taken):
    i < warmup:   (i + 1) / warmup                       reaches 1 at the last warm-up step
    otherwise:    final + (1 - final) * (1 + cos(pi p)) / 2,  p = (i - warmup) / (iterations - 1 - warmup)
so the first step after warm-up runs at the base lr and the last one (i = iterations - 1) at
final_fraction * base lr. A class rather than a closure: LambdaLR saves its __dict__ in state_dict.
"""

from __future__ import annotations

import math


class WarmupCosine:
    def __init__(self, iterations: int, warmup: int, final_fraction: float = 0.0) -> None:
        if iterations < 1:
            raise ValueError(f"iterations must be >= 1, got {iterations}")
        if not 0 <= warmup <= iterations:
            raise ValueError(f"warmup must lie in [0, iterations={iterations}], got {warmup}")
        if not 0.0 <= final_fraction <= 1.0:
            raise ValueError(f"final_fraction must lie in [0, 1], got {final_fraction}")
        self.iterations = iterations
        self.warmup = warmup
        self.final_fraction = final_fraction

    def __call__(self, iteration: int) -> float:
        if iteration < self.warmup:
            return (iteration + 1) / self.warmup
        decay_steps = self.iterations - 1 - self.warmup
        if decay_steps <= 0:
            return 1.0
        progress = min(1.0, (iteration - self.warmup) / decay_steps)
        return self.final_fraction + (1 - self.final_fraction) * 0.5 * (1 + math.cos(math.pi * progress))
