"""Mission files: the shipped configs parse; broken files are refused with the key path named,
by the parser and by the command line alike (exit code 2, one line, nothing written)."""

import tomllib
from pathlib import Path

import pytest

from gcs.cli import main
from gcs.mission import MissionError, load_mission, parse_mission
from tests.helpers import CONFIGS, fleet_toml, gcs_cli

GOOD = """
[mission]
name = "t"
duration_s = 10.0

[[vehicles]]
name = "A"
path = { kind = "line", from_m = [0, 0, 1], to_m = [3, 0, 1] }

[[vehicles]]
name = "B"
path = { kind = "bezier", control_points_m = [[0, 2, 1], [2, 2, 2], [3, 2, 1]] }
"""


def test_shipped_configs_parse():
    for f in sorted(CONFIGS.glob("*.toml")):
        m = load_mission(f)
        assert len(m.vehicles) >= 1 and m.mission.duration_s > 0


def test_defaults_and_overrides():
    m = parse_mission(tomllib.loads(GOOD + "\n[vehicle]\nmass_kg = 1.5\n"), "t.toml")
    assert [v.instance for v in m.vehicles] == [0, 1]
    assert m.vehicles[0].params.mass_kg == 1.5
    assert m.vehicles[0].initial_position_m == (0.0, 0.0, 0.0)  # below the path start
    assert m.network.links == (("A", "B"),)  # complete graph by default
    assert m.coordination.mode == "tcpf" and m.mission.control_rate_hz == 100


# (what is changed, expected fragment of the one-line message)
BROKEN = [
    ("[mission]\nduration_s = 1.0\n", "t.toml: mission.name: is required"),
    (GOOD.replace("duration_s = 10.0", "duration_s = -1.0"), "mission.duration_s: must be > 0"),
    (
        GOOD.replace("duration_s = 10.0", 'duration_s = "ten"'),
        "mission.duration_s: must be a number",
    ),
    (GOOD.replace("duration_s = 10.0", "duration_s = nan"), "mission.duration_s: must be finite"),
    (
        GOOD.replace("duration_s = 10.0", "duration_s = 10.0\nspeed = 1"),
        "mission.speed: unknown key",
    ),
    (GOOD + "\n[gains]\nk_x = 0\n", "gains.k_x: must be > 0"),
    (
        GOOD.replace("duration_s = 10.0", "duration_s = 10.0\nkeep_apart_m = -0.5"),
        "mission.keep_apart_m: must be >= 0",
    ),
    (
        GOOD.replace("duration_s = 10.0", "duration_s = 10.0\nkeep_apart_rate = 0"),
        "mission.keep_apart_rate: must be > 0",
    ),
    (GOOD + '\n[coordination]\nmode = "magic"\n', "coordination.mode: must be one of"),
    (
        GOOD + "\n[coordination]\nalpha_filter_s = 0.005\n",
        "coordination.alpha_filter_s: must be 0 (off) or at least two control periods, 0.02 s",
    ),
    (GOOD.replace('name = "B"', 'name = "A"'), "vehicles[1].name: duplicates vehicles[0].name"),
    (GOOD.replace('name = "B"', 'name = "B"\ninstance = 0'), "vehicles[1].instance: duplicates"),
    (GOOD.replace('kind = "line"', 'kind = "spiral"'), "vehicles[0].path.kind: must be one of"),
    (
        GOOD.replace("to_m = [3, 0, 1]", "to_m = [3, 0]"),
        "vehicles[0].path.to_m: must be a list of 3",
    ),
    (GOOD.replace("to_m = [3, 0, 1]", "to_m = [0, 0, 1]"), "vehicles[0].path.to_m: must differ"),
    (
        GOOD.replace("[[0, 2, 1], [2, 2, 2], [3, 2, 1]]", "[[0, 2, 1]]"),
        "vehicles[1].path.control_points_m: needs at least 2 points",
    ),
    (
        GOOD + '\n[network]\nlinks = [["A", "Z"]]\n',
        "network.links[0]: names an unknown vehicle 'Z'",
    ),
    (GOOD + '\n[network]\nlinks = [["A", "A"]]\n', "network.links[0]: links a vehicle to itself"),
    (GOOD + "\n[network]\nloss_probability = 1.5\n", "network.loss_probability: must be <= 0.99"),
    (
        GOOD + '\n[[network.dropouts]]\nlink = "*"\nstart_s = 3.0\nend_s = 2.0\n',
        "network.dropouts[0].end_s: must be after start_s",
    ),
    (
        GOOD + '\n[[disturbances]]\nvehicle = "Q"\nkind = "wind"\nstart_s = 1\nend_s = 2\n'
        "force_n = [1, 0, 0]\n",
        "disturbances[0].vehicle: names an unknown vehicle",
    ),
    (
        GOOD.replace('name = "A"', 'name = "A"\ninitial_position_m = [0, 0, 2]'),
        "vehicles[0].path: must start above the vehicle's initial position",
    ),
    (GOOD + '\n[vehicle]\nautopilot = "px5"\n', "vehicle.autopilot: must be one of"),
    (GOOD + '\n[vehicle]\nestimator = "kalman"\n', "vehicle.estimator: must be one of"),
    (GOOD + '\n[gains]\ndisturbance = "magic"\n', "gains.disturbance: must be one of"),
    (GOOD + "\n[gains]\nvelocity_blend_s = -1\n", "gains.velocity_blend_s: must be >= 0"),
    (GOOD + "\n[vehicle]\ndrag_n_s_per_m = -0.5\n", "vehicle.drag_n_s_per_m: must be >= 0"),
    (GOOD.replace("[mission]", "[mision]"), "t.toml: mision: unknown key"),
    ("[mission\nname=", "t.toml: is not valid TOML"),
    (GOOD.replace('name = "t"', "name = 7"), "mission.name: must be a non-empty string (got 7)"),
    (GOOD + "\n[vehicle]\nmass_kg = inf\n", "vehicle.mass_kg: must be finite"),
    (
        GOOD.replace("to_m = [3, 0, 1]", "to_m = [3, nan, 1]"),
        "vehicles[0].path.to_m: must be a list of 3 finite numbers [x, y, z] (got [3, nan, 1])",
    ),
    (GOOD.replace('path = { kind = "line"', 'xpath = { kind = "line"'), "vehicles[0].xpath"),
    (
        GOOD.replace("duration_s = 10.0", "duration_s = 0.5"),  # 3 m in 0.5 s
        "vehicles[0].path: needs",
    ),
    (
        GOOD + '\n[[network.dropouts]]\nlink = ["A", "B"]\nstart_s = 0.0\nend_s = 11.0\n',
        "network: the link schedule never connects the graph",
    ),
    (
        GOOD + '\n[security]\nsigning_key_file = "missing.key"\n',
        "security.signing_key_file",
    ),
    (
        GOOD + '\n[[network.session_outages]]\nvehicle = "Q"\nstart_s = 1.0\nend_s = 2.0\n',
        "network.session_outages[0].vehicle: names an unknown vehicle",
    ),
    (GOOD + "\n[realtime]\nmax_deadline_miss_fraction = 1.5\n", "realtime.max_deadline_miss"),
    (GOOD + "\n[realtime]\nmax_tick_lateness_p95_ms = 0\n", "realtime.max_tick_lateness_p95"),
    (GOOD + "\n[realtime]\nwatch = 1\n", "realtime.watch: unknown key"),
]


@pytest.mark.parametrize("command", ["check", "sim", "run"])
@pytest.mark.parametrize("text,expected", BROKEN, ids=[e for _, e in BROKEN])
def test_broken_mission_is_refused_alike_by_check_sim_and_run(
    tmp_path: Path, capsys, command, text, expected
):
    f = tmp_path / "t.toml"
    f.write_text(text)
    out = tmp_path / "out"
    extra = [] if command == "check" else ["--out", str(out)]
    # ports that nothing may open: a refusal must come before any socket
    if command == "run":
        extra += ["--quiet", "--ground-port-base", "1", "--vehicle-port-base", "1"]
    assert main([command, str(f), *extra]) == 2
    captured = capsys.readouterr()
    err = captured.err
    assert captured.out == ""
    assert err.count("\n") == 1 and err.startswith(f"gcs {command}: ")
    assert expected.replace("t.toml", str(f)) in err
    assert not out.exists()  # nothing half-started


def test_missing_file(tmp_path: Path):
    with pytest.raises(MissionError, match="no such file"):
        load_mission(tmp_path / "nope.toml")


def test_cli_subprocess_exit_code_and_single_line(tmp_path: Path):
    f = tmp_path / "bad.toml"
    f.write_text(GOOD.replace("duration_s = 10.0", "duration_s = 0"))
    r = gcs_cli("sim", str(f), "--out", str(tmp_path / "out"))
    assert r.returncode == 2
    assert r.stdout == ""
    assert r.stderr.strip() == f"gcs sim: {f}: mission.duration_s: must be > 0 (got 0.0)"
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("text,expected", BROKEN[::6], ids=[e for _, e in BROKEN[::6]])
def test_gcs_run_refuses_broken_missions_before_anything_starts(tmp_path: Path, text, expected):
    f = tmp_path / "t.toml"
    f.write_text(text)
    out = tmp_path / "run"
    r = gcs_cli(
        "run",
        str(f),
        "--out",
        str(out),
        "--quiet",
        "--ground-port-base",
        "1",
        "--vehicle-port-base",
        "1",
        "--zenoh-base-port",
        "1",
        timeout=60,
    )
    assert r.returncode == 2, r.stderr
    assert r.stderr.count("\n") == 1 and expected.replace("t.toml", str(f)) in r.stderr
    assert not out.exists()  # no folder, no simulator, no socket


def test_gcs_run_refuses_a_missing_key_and_an_unknown_shard(tmp_path: Path):
    f = tmp_path / "k.toml"
    f.write_text(GOOD + '\n[security]\nsigning_key_file = "missing.key"\n')
    r = gcs_cli("run", str(f), "--quiet", timeout=60)
    assert (
        r.returncode == 2
        and "security.signing_key_file" in r.stderr
        and "no such key file" in r.stderr
    )
    bad_key = tmp_path / "short.key"
    bad_key.write_text("abcd")
    f.write_text(GOOD + '\n[security]\nsigning_key_file = "short.key"\n')
    r = gcs_cli("check", str(f), timeout=60)
    assert r.returncode == 2 and "32 bytes" in r.stderr and "abcd" not in r.stderr
    g = tmp_path / "g.toml"
    g.write_text(GOOD)
    r = gcs_cli("run", str(g), "--vehicles", "A,Q", "--quiet", timeout=60)
    assert r.returncode == 2 and "--vehicles" in r.stderr and "'A,Q'" in r.stderr


def test_final_lines_round_their_figures():
    from gcs.summary import format_figure

    assert format_figure(0.030151128800000038, ".2f") == "0.03"
    assert format_figure(2.2548019396918013, ".2f") == "2.25"
    nan, inf = float("nan"), float("inf")
    assert format_figure(None, ".2f") == format_figure(nan, ".2f") == format_figure(inf, ".1f")
    assert format_figure(inf, ".1f") == "n/a"


def test_gcs_keygen_writes_a_key_only_its_owner_reads_and_keeps_one_that_exists(tmp_path: Path):
    from gcs.mavlink.signing import load_key

    k = tmp_path / "fleet.key"
    r = gcs_cli("keygen", str(k), timeout=60)
    assert r.returncode == 0 and f'signing_key_file = "{k}"' in r.stdout
    assert len(load_key(k)) == 32 and (k.stat().st_mode & 0o777) == 0o600
    first = k.read_text()
    r = gcs_cli("keygen", str(k), timeout=60)
    assert r.returncode == 2 and "exists (--force replaces it)" in r.stderr
    assert k.read_text() == first
    assert gcs_cli("keygen", str(k), "--force", timeout=60).returncode == 0
    assert k.read_text() != first


@pytest.mark.parametrize(
    "extra,named",
    [
        (["--host", "10.0.0.2"], "--host 10.0.0.2"),
        (["--zenoh-host", "0.0.0.0"], "--zenoh-host 0.0.0.0"),
        (["--zenoh-router", "tcp/10.0.0.1:7447"], "--zenoh-router tcp/10.0.0.1:7447"),
        (["--fleet", "FLEET"], "A at udpin://0.0.0.0:14550"),
    ],
)
def test_gcs_run_refuses_to_leave_loopback_without_a_key(tmp_path: Path, extra, named):
    """Off loopback without a key: one line naming what leaves the host and the cure, exit 2,
    nothing started; with a key, or --insecure, it is not refused (--fleet's vehicles are not
    there, so that flight ends at the heartbeat wait, which is not what is tested here)."""
    g = tmp_path / "g.toml"
    g.write_text(GOOD)
    fleet = tmp_path / "fleet.toml"
    fleet.write_text(
        "".join(
            f'[[vehicles]]\nname = "{n}"\nendpoint = "udpin://0.0.0.0:14550"\nsysid = {i + 1}\n'
            for i, n in enumerate(("A", "B"))
        )
    )
    args = [str(fleet) if a == "FLEET" else a for a in extra]
    r = gcs_cli("run", str(g), *args, "--quiet", "--out", str(tmp_path / "run"), timeout=60)
    assert r.returncode == 2, r.stderr
    (line,) = r.stderr.strip().splitlines()
    assert f"{g}: security: has no signing key, and {named} leaves this host" in line
    assert "gcs keygen" in line and "--insecure" in line
    assert not (tmp_path / "run").exists()
    # the same options resolve with a key, or with --insecure (nothing flown here)
    from gcs.cli import build_parser
    from gcs.commands.run import options
    from gcs.mission import load_mission

    m = load_mission(g)
    for more, key in (([], bytes(32)), (["--insecure"], None)):
        parsed = build_parser().parse_args(["run", str(g), *args, *more, "--quiet"])
        opt = options(parsed, m, key)
        assert opt.signing_key == key


def test_a_fleet_file_can_name_the_key_for_a_mission_that_names_none(tmp_path: Path):
    """signing_key_file in the fleet file (relative to it): the run is signed with it, so off
    loopback it is not refused; a key the mission names already, or one that cannot be
    loaded, is the fleet file's mistake, in one line."""
    from gcs.cli import build_parser
    from gcs.commands.run import options
    from gcs.mavlink.signing import load_key
    from gcs.mission import load_mission
    from gcs.mission.fleet_file import keyed, load_fleet

    g = tmp_path / "g.toml"
    g.write_text(GOOD)
    assert gcs_cli("keygen", str(tmp_path / "fleet.key"), timeout=60).returncode == 0
    body = "".join(
        f'[[vehicles]]\nname = "{n}"\nendpoint = "udpin://0.0.0.0:14550"\nsysid = {i + 1}\n'
        for i, n in enumerate(("A", "B"))
    )
    fleet = tmp_path / "fleet.toml"
    fleet.write_text('signing_key_file = "fleet.key"\n' + body)
    m = load_mission(g)
    loaded = load_fleet(fleet, m)
    signed = keyed(m, loaded)
    assert signed.security.signing and not m.security.signing
    args = build_parser().parse_args(["run", str(g), "--fleet", str(fleet), "--quiet"])
    args.fleet_file = loaded  # as gcs run's main hands it on
    key = load_key(tmp_path / "fleet.key")
    assert options(args, signed, key).signing_key == key  # not refused: it is signed
    fleet.write_text('signing_key_file = "missing.key"\n' + body)
    r = gcs_cli("run", str(g), "--fleet", str(fleet), "--quiet", timeout=60)
    assert r.returncode == 2 and f"{fleet}: signing_key_file: " in r.stderr, r.stderr
    assert "no such key file" in r.stderr
    g.write_text(GOOD + '\n[security]\nsigning_key_file = "fleet.key"\n')
    fleet.write_text('signing_key_file = "fleet.key"\n' + body)
    r = gcs_cli("run", str(g), "--fleet", str(fleet), "--quiet", timeout=60)
    assert r.returncode == 2 and "the mission names a key already" in r.stderr, r.stderr


def test_fleet_file_mistakes_are_one_line_each(tmp_path: Path, capsys):
    """Each mistake in a fleet file: exit 2, one line naming the file, the key and the value,
    before anything starts (gcs run's main in this process; the exit code of the process for
    a mistake is test_cli_subprocess_exit_code_and_single_line's)."""
    mission_file = CONFIGS / "square_swap.toml"
    good = [(n, "udpin://127.0.0.1:14550", k) for k, n in enumerate("ABCD", start=1)]
    text = fleet_toml(good)
    cases = [
        (text.replace("udpin://", "udpn://", 1), "vehicles[0].endpoint: unknown kind"),
        (text.replace('name = "D"', 'name = "E"'), "vehicles[3].name: is no vehicle"),
        (fleet_toml(good[:3]), "vehicles: has no entry for vehicle D"),
        (text.replace("sysid = 4", "sysid = 3"), "vehicles[3].sysid: is C's too"),
        (text.replace("sysid = 4", "sysid = 300"), "vehicles[3].sysid: must be 1..255"),
        (fleet_toml(good, "betaflight"), "vehicles[0].autopilot: must be one of"),
        (text + "radio = 1\n", "radio: unknown key"),
        (
            text.replace("sysid = 1\n", "sysid = 1\ncapacity_bytes_per_s = 900\n"),
            "vehicles[1].capacity_bytes_per_s: differs from A's on the same endpoint",
        ),
        (text.replace("sysid = 2\n", "sysid = 2\nodometry_hz = 0\n"), "odometry_hz"),
        (
            text.replace("sysid = 2\n", 'sysid = 2\nfirmware = "v1.16"\n'),
            "vehicles[1].firmware: must be a version such as",
        ),
    ]
    for k, (fleet_text, expected) in enumerate(cases):
        f = tmp_path / f"fleet{k}.toml"
        f.write_text(fleet_text)
        out = tmp_path / f"run{k}"
        argv = ["run", str(mission_file), "--fleet", str(f), "--out", str(out), "--quiet"]
        assert main(argv) == 2, expected
        captured = capsys.readouterr()
        lines = captured.err.strip().splitlines()
        assert len(lines) == 1 and str(f) in lines[0] and expected in lines[0], lines
        assert not out.exists()
