"""The test order under pytest-xdist: the slow tests dealt to the fronts of the workers' first shares."""

import pytest

from xdist_order import dealt_to_workers


class FakeItem:
    def __init__(self, name: str, slow: bool) -> None:
        self.name, self.slow = name, slow

    def get_closest_marker(self, name: str):
        return pytest.mark.slow if name == "slow" and self.slow else None

    def __repr__(self) -> str:
        return self.name


def test_each_share_starts_with_its_deal_of_the_slow_tests_and_nothing_is_lost():
    items = [FakeItem(f"t{index}", slow=index % 7 == 3) for index in range(40)]
    slow = [item for item in items if item.slow]
    dealt = dealt_to_workers(items, 3)
    assert sorted(dealt, key=items.index) == items
    shares = [dealt[0:13], dealt[13:26], dealt[26:40]]  # xdist's worksteal: 40 // 3, then 27 // 2, then the rest
    for worker, share in enumerate(shares):
        front = slow[worker::3]
        assert share[:len(front)] == front
        rest = share[len(front):]
        assert not any(item.slow for item in rest) and rest == sorted(rest, key=items.index)


def test_one_worker_runs_the_slow_tests_first_in_their_order():
    items = [FakeItem(f"t{index}", slow=index in (2, 5)) for index in range(6)]
    assert [item.name for item in dealt_to_workers(items, 1)] == ["t2", "t5", "t0", "t1", "t3", "t4"]
