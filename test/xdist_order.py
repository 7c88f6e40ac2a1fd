"""The order the tests run in under pytest-xdist's work stealing (test/conftest.py applies it)."""


def dealt_to_workers(items: list, workers: int) -> list:
    """The slowest tests first, the order otherwise kept: the workers then end on short tests, not
    one of them on a 30-second test while the others idle. Under pytest-xdist's work stealing each
    of the W workers starts on one contiguous share of the collection (the shares' sizes computed as
    its scheduler does) and the others steal from its end only once they run dry; so the slow tests
    are dealt round-robin to the fronts of the shares, or the first worker would run them all in a
    row (docs/testing.md: 154 s against 164-171 s)."""
    slow = [item for item in items if item.get_closest_marker("slow") is not None]
    rest = iter(item for item in items if item.get_closest_marker("slow") is None)
    dealt, remaining = [], len(items)
    for worker in range(workers):
        share = remaining // (workers - worker)
        remaining -= share
        front = slow[worker::workers]
        dealt += front + [next(rest) for _ in range(share - len(front))]
    return dealt
