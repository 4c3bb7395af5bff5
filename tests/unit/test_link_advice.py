"""Topology advice (gcs.control.topology, gcs.link_advice): the links that make eq 29's
consensus settle in time, and the mission file with them added."""

from __future__ import annotations

import tomllib

import numpy as np
import pytest

from gcs.check import check_report
from gcs.control.analysis import consensus_settling
from gcs.control.coordination import TCParams, laplacian
from gcs.control.topology import advise_links
from gcs.link_advice import with_links
from gcs.mission import load_mission
from gcs.mission.generate import RingSpec, ring_mission


def ring(n: int) -> np.ndarray:
    a = np.zeros((n, n), dtype=bool)
    for i in range(n):
        a[i, (i + 1) % n] = a[(i + 1) % n, i] = True
    return a


def test_the_greedy_links_raise_lambda_2_until_the_consensus_settles_in_time():
    n, tc = 32, TCParams()
    a = ring(n)
    L = laplacian(a.astype(float))
    slow = consensus_settling(L, tc).settling_s
    adv = advise_links(L, a, 1.0, tc, 1.0, target_s=slow / 4, max_links=4 * n)
    assert adv.met and 0 < len(adv.links) < n
    assert adv.settling_s[0] == pytest.approx(slow) and adv.settling_s[1] <= slow / 4
    assert adv.lambda_2[1] > 3 * adv.lambda_2[0]
    for i, j in adv.links:  # new links, each once
        assert i < j and not a[i, j]
    assert len(set(adv.links)) == len(adv.links)
    # the first link splits the ring in halves: the chord between opposite vehicles
    i, j = adv.links[0]
    assert j - i == n // 2
    # the graph with them settles as said
    b = a.copy()
    for i, j in adv.links:
        b[i, j] = b[j, i] = True
    assert consensus_settling(laplacian(b.astype(float)), tc).settling_s == pytest.approx(
        adv.settling_s[1]
    )


def test_a_graph_that_settles_in_time_or_a_complete_one_gets_no_links():
    tc = TCParams()
    full = ~np.eye(6, dtype=bool)
    L = laplacian(full.astype(float))
    assert advise_links(L, full, 1.0, tc, 1.0, 1e-3, 100).links == []
    a = ring(6)
    assert advise_links(laplacian(a.astype(float)), a, 1.0, tc, 1.0, 100.0, 100).links == []


def test_gcs_check_advises_the_held_ring_and_its_mission_file_with_them_settles(tmp_path):
    src = tmp_path / "ring.toml"
    src.write_text(ring_mission(RingSpec(count=24)))
    mission = load_mission(src)
    r = check_report(mission)
    adv = r["consensus"]["advice"]
    hold = min(d.end_s - d.start_s for d in mission.disturbances if d.kind == "hold")
    assert adv["target_s"] == hold and adv["met"] and adv["links"]
    assert r["consensus"]["settling_s"] > hold >= adv["settling_s"][1]
    out = tmp_path / "advised.toml"
    out.write_text(with_links(src.read_text(), adv["links"]))
    again = check_report(load_mission(out))
    assert again["consensus"]["settling_s"] == pytest.approx(adv["settling_s"][1], rel=1e-9)
    assert again["consensus"]["advice"]["links"] == []


def test_links_are_added_to_one_line_or_many_and_a_file_without_links_is_refused():
    one = '[network]\nlinks = [["A", "B"], ["B", "C"]]\nloss_probability = 0.1\n'
    many = '[network]\nlinks = [\n  ["A", "B"],\n  ["B", "C"],\n]\n\n[[network.dropouts]]\n'
    for text in (one, many):
        got = tomllib.loads(with_links(text, [["A", "C"]]))["network"]["links"]
        assert got == [["A", "B"], ["B", "C"], ["A", "C"]]
    for text in ("[network]\nloss_probability = 0.1\n", "[mission]\nname = 'x'\n"):
        with pytest.raises(ValueError, match="every pair"):
            with_links(text, [["A", "C"]])
