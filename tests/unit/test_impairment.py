"""vehicle_sim.impairment: loss, latency, jitter and a bandwidth with a small buffer, on a
clock given to it; frames never reordered."""

from __future__ import annotations

import pytest

from vehicle_sim.impairment import Impairer, LinkImpairment


def test_loss_latency_and_jitter_in_order():
    imp = Impairer(LinkImpairment(loss=0.2, latency_s=0.05, jitter_s=0.02, seed=3))
    arrivals = [imp.arrival(k * 0.001, 50) for k in range(10_000)]
    kept = [(k * 0.001, a) for k, a in enumerate(arrivals) if a is not None]
    assert len(kept) / 10_000 == pytest.approx(0.8, abs=0.02)
    assert all(0.05 - 1e-12 <= a - t <= 0.07 + 0.001 for t, a in kept[:50] if a is not None)
    times = [a for _, a in kept]
    assert times == sorted(times)  # a radio does not reorder
    assert imp.stats.lost + imp.stats.passed == 10_000


def test_a_radio_carries_its_bandwidth_and_drops_the_rest():
    """10 kB/s offered to a 5,760 B/s link for 10 s: about 5,760 B/s arrive, the rest is
    dropped by the full buffer, and no frame waits longer than the buffer holds."""
    imp = Impairer(LinkImpairment(bytes_per_s=5760.0, buffer_s=0.35))
    carried = 0
    worst = 0.0
    for k in range(1000):
        t = k * 0.01  # a frame of 100 B every 10 ms: 10 kB/s
        a = imp.arrival(t, 100)
        if a is not None:
            carried += 100
            worst = max(worst, a - t)
    assert carried / 10.0 == pytest.approx(5760.0, rel=0.05)
    assert imp.stats.overflowed > 0 and worst <= 0.35 + 100 / 5760.0 + 1e-9


def test_a_clean_link_is_off():
    assert not LinkImpairment().on and LinkImpairment(loss=0.1).on
