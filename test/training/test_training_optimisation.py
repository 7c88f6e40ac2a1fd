"""LAMB against a hand computation, and the warm-up + cosine schedule's values."""

from __future__ import annotations

import math

import pytest
import torch

from pa_bicoop_ros.training.lamb import Lamb
from pa_bicoop_ros.training.schedule import WarmupCosine


def test_one_lamb_step_matches_the_hand_computation():
    # Step 1: m_hat = g and v_hat = g^2, so r = g / (|g| + 1e-6) element-wise.
    decayed = torch.tensor([3.0, 4.0], dtype=torch.float64, requires_grad=True)  # ||w|| = 5
    zero = torch.zeros(2, dtype=torch.float64, requires_grad=True)  # ||w|| = 0: trust ratio 1
    large = torch.tensor([30.0, 40.0], dtype=torch.float64, requires_grad=True)  # ||w|| = 50, clamped to 10
    optimizer = Lamb(
        [{"params": [decayed], "weight_decay": 0.1}, {"params": [zero, large], "weight_decay": 0.0}],
        lr=0.01, betas=(0.9, 0.999), eps=1e-6, max_trust_norm=10.0,
    )
    decayed.grad = torch.tensor([0.5, -1.0], dtype=torch.float64)
    zero.grad = torch.tensor([2.0, -2.0], dtype=torch.float64)
    large.grad = torch.tensor([1.0, 1.0], dtype=torch.float64)
    optimizer.step()
    # u = r + 0.1 w = [1.299998, -0.599999], ||u|| = 1.43177987, trust = 5 / ||u|| = 3.49215693,
    # w - 0.01 * trust * u:
    torch.testing.assert_close(decayed.detach(),
                               torch.tensor([2.9546020297528717, 4.020952906658525], dtype=torch.float64))
    # trust 1: w = -0.01 * r
    torch.testing.assert_close(zero.detach(), torch.tensor([-0.009999995, 0.009999995], dtype=torch.float64))
    # trust = min(50, 10) / ||r|| = 10 / 1.41421215 = 7.07107488
    torch.testing.assert_close(large.detach(),
                               torch.tensor([29.929289321881345, 39.92928932188134], dtype=torch.float64))
    state = optimizer.state[decayed]
    assert float(state["step"]) == 1.0
    torch.testing.assert_close(state["exp_avg"], torch.tensor([0.05, -0.1], dtype=torch.float64))
    torch.testing.assert_close(state["exp_avg_sq"], torch.tensor([0.00025, 0.001], dtype=torch.float64))


def test_lamb_refuses_bad_hyperparameters():
    parameter = torch.zeros(1, requires_grad=True)
    with pytest.raises(ValueError, match="betas"):
        Lamb([parameter], betas=(1.0, 0.999))
    with pytest.raises(ValueError, match="eps"):
        Lamb([parameter], eps=0.0)


def test_the_schedule_warms_up_linearly_then_decays_by_a_cosine_to_the_final_fraction():
    schedule = WarmupCosine(iterations=101, warmup=10, final_fraction=0.1)
    assert schedule(0) == pytest.approx(0.1)  # warm-up start: 1 / warmup
    assert schedule(4) == pytest.approx(0.5)
    assert schedule(9) == pytest.approx(1.0)  # warm-up end
    assert schedule(10) == pytest.approx(1.0)  # the first decay step at the base lr
    # half-way through the decay (iteration 10 + 45): final + (1 - final) / 2
    assert schedule(55) == pytest.approx(0.55)
    assert schedule(100) == pytest.approx(0.1)  # the final iteration
    values = [schedule(i) for i in range(10, 101)]
    assert all(a >= b for a, b in zip(values, values[1:]))
    assert WarmupCosine(5, 0)(0) == 1.0
    with pytest.raises(ValueError, match="warmup"):
        WarmupCosine(5, 6)


def test_the_schedule_drives_lambda_lr_and_survives_its_state_dict():
    parameter = torch.zeros(1, requires_grad=True)
    optimizer = torch.optim.SGD([parameter], lr=2.0)
    scheduler = torch.optim.lr_scheduler.LambdaLR(optimizer, WarmupCosine(20, 4))
    rates = []
    for _ in range(6):
        rates.append(optimizer.param_groups[0]["lr"])
        optimizer.step()
        scheduler.step()
    assert rates[:5] == pytest.approx([0.5, 1.0, 1.5, 2.0, 2.0])
    assert rates[5] == pytest.approx(2.0 * (0.5 * (1 + math.cos(math.pi / 15))))
    assert scheduler.state_dict()["lr_lambdas"][0] == {"iterations": 20, "warmup": 4, "final_fraction": 0.0}
