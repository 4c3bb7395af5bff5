"""``gcs results``: a Markdown file's measured tables made again by the commands they name, and
``gcs check``'s warning for paths that cross (the worked example of the README)."""

from __future__ import annotations

from pathlib import Path

import pytest

from gcs.check import check_report
from gcs.cli import main
from gcs.mission import load_mission
from gcs.tools.results import find_blocks, regenerate

DOC = """# Results

Some prose that stays.

<!-- results: gcs variants configs/a.toml -->
*Made by `gcs variants configs/a.toml`.*

| old | table |
|---|---|
<!-- /results -->

More prose.

<!-- results: gcs bench --quick -->
old
<!-- /results -->

<!-- results: gcs broken -->
kept as it was
<!-- /results -->
"""


def fake_run(command: str) -> tuple[int, str, str]:
    if command.endswith("a.toml"):
        return 0, "flying...\n| variant | x |\n|---|---|\n| default | 1.00 |\n", ""
    if "bench" in command:
        return 0, "real-time factor 9.1x\n  N  cost\n", ""
    return 3, "", "gcs broken: something\n"


def test_blocks_are_made_again_and_the_text_around_them_stays(tmp_path):
    doc = tmp_path / "r.md"
    doc.write_text(DOC)
    said: list[str] = []
    assert regenerate(doc, run=fake_run, say=said.append) == 1
    text = doc.read_text()
    assert "| default | 1.00 |" in text and "| old | table |" not in text
    assert "flying..." not in text  # a table, when there is one, is all that is kept
    assert "```\nreal-time factor 9.1x\n  N  cost\n```" in text  # else the output, as code
    assert "kept as it was" in text
    assert "Some prose that stays." in text and "More prose." in text
    assert text.count("*Made by `gcs variants configs/a.toml`.*") == 1
    assert "failed (3): gcs broken: gcs broken: something" in said
    # made again, the blocks are where they were: the same three commands
    assert [b.command for b in find_blocks(doc, text.splitlines())] == [
        "gcs variants configs/a.toml",
        "gcs bench --quick",
        "gcs broken",
    ]
    # --only runs the blocks whose command contains the text
    calls: list[str] = []
    regenerate(doc, "bench", run=lambda c: (calls.append(c), fake_run(c))[1], say=said.append)
    assert calls == ["gcs bench --quick"]


@pytest.mark.parametrize(
    ("text", "said"),
    [
        ("<!-- results: gcs a -->\n", "r.md:1: the block of 'gcs a' is not closed"),
        ("<!-- /results -->\n", "r.md:1: <!-- /results --> closes no block"),
        (
            "<!-- results: gcs a -->\n<!-- results: gcs b -->\n",
            "r.md:2: a results block opens inside another",
        ),
    ],
)
def test_a_broken_file_is_one_line_and_exit_2(tmp_path, capsys, text, said):
    doc = tmp_path / "r.md"
    doc.write_text(text)
    assert main(["results", str(doc)]) == 2
    assert capsys.readouterr().err.strip().endswith(said)
    assert doc.read_text() == text


def test_the_repository_results_name_their_commands(capsys):
    doc = Path(__file__).resolve().parents[2] / "docs" / "results.md"
    assert main(["results", str(doc), "--list"]) == 0
    commands = capsys.readouterr().out.split("\n")
    assert "gcs variants configs/square_swap_held.toml" in commands
    assert all(c.startswith("gcs ") for c in commands if c)


def test_check_warns_when_two_paths_meet_at_equal_gamma(tmp_path):
    mission = tmp_path / "crossing.toml"
    crossing = """
[mission]
name = "crossing"
duration_s = 10.0

[[vehicles]]
name = "A"
path = {{ kind = "line", from_m = [-3.0, 0.0, 1.5], to_m = [3.0, 0.0, 1.5] }}

[[vehicles]]
name = "B"
path = {{ kind = "line", from_m = [0.0, -3.0, {z}], to_m = [0.0, 3.0, {z}] }}
"""
    mission.write_text(crossing.format(z=1.5))
    r = check_report(load_mission(mission))
    assert r["closest_approach"]["distance_m"] == pytest.approx(0.0, abs=1e-9)
    assert any(w.startswith("paths A and B come within 0.00 m") for w in r["warnings"])
    mission.write_text(crossing.format(z=3.0))  # the README's fix: B flies 1.5 m higher
    r = check_report(load_mission(mission))
    assert r["closest_approach"]["distance_m"] == pytest.approx(1.5)
    assert not any("come within" in w for w in r["warnings"])


def test_two_tables_printed_apart_stay_two_tables():
    from gcs.tools.results import render

    out = "| a |\n|---|\n| 1 |\n\nsome text\n| b |\n|---|\n| 2 |\n"
    body = render("gcs bench cpu", out)[2:]
    assert body == ["| a |", "|---|", "| 1 |", "", "| b |", "|---|", "| 2 |"]
