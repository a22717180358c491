"""BlueSky .scn interchange: projection, export, the reader's subset and errors, round trips."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

from nfair_env.atmosphere import cas2tas, tas2cas
from nfair_env.scenarios import from_bluesky, make_scenario, to_bluesky
from nfair_env.scenarios.bluesky import BS_KT, R_EARTH, Projection
from nfair_env.units import FT, NM
from training.cli import main as cli_main

T0 = "00:00:00.00>"


def _roundtrip(sc, tmp_path, **kw):
    p = tmp_path / "x.scn"
    to_bluesky(sc, p, **{k: v for k, v in kw.items() if k in ("ref", "default_type", "area")})
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # an exported file has no ignored commands
        return from_bluesky(p, **{k: v for k, v in kw.items() if k in ("use_types",)})


def _assert_same_traffic(a, b, pos_atol=1e-3):
    np.testing.assert_allclose(b.start_pos, a.start_pos, rtol=0, atol=pos_atol)
    np.testing.assert_allclose(b.goal_pos, a.goal_pos, rtol=0, atol=pos_atol)
    np.testing.assert_allclose(np.angle(np.exp(1j * (b.start_heading - a.start_heading))), 0, atol=1e-8)
    np.testing.assert_allclose(np.angle(np.exp(1j * (b.goal_heading - a.goal_heading))), 0, atol=1e-7)
    np.testing.assert_allclose(b.limits.u_desired, a.limits.u_desired, rtol=0, atol=1e-4)
    np.testing.assert_allclose(b.sep_h, a.sep_h, rtol=1e-9)
    np.testing.assert_allclose(b.sep_v, a.sep_v, rtol=1e-9)
    assert b.lookahead == pytest.approx(a.lookahead, rel=1e-9)
    assert b.workspace.shape == "cylinder"
    assert b.workspace.radius == pytest.approx(a.workspace.radius, abs=1e-2)
    assert (b.workspace.z_min, b.workspace.z_max) == pytest.approx((a.workspace.z_min, a.workspace.z_max), abs=1e-3)
    np.testing.assert_allclose(b.workspace.center, a.workspace.center, atol=1e-3)


# --- projection ---------------------------------------------------------------------------

@pytest.mark.parametrize("ref", [(52.0, 4.0), (0.0, 0.0), (-33.9, 151.2), (64.1, -21.9), (10.0, 179.5)])
def test_projection_is_azimuthal_equidistant_and_invertible(ref):
    proj = Projection(*ref)
    rng = np.random.default_rng(0)
    x, y = rng.uniform(-300 * NM, 300 * NM, (2, 500))
    lat, lon = proj.to_latlon(x, y)
    x2, y2 = proj.to_xy(lat, lon)
    np.testing.assert_allclose(np.c_[x2, y2], np.c_[x, y], atol=1e-6)
    # distance from the reference is the great-circle distance (haversine)
    la0, lo0, la, lo = map(np.radians, (ref[0], ref[1], lat, lon))
    hav = 2 * R_EARTH * np.arcsin(np.sqrt(np.sin((la - la0) / 2) ** 2 + np.cos(la0) * np.cos(la) * np.sin((lo - lo0) / 2) ** 2))
    np.testing.assert_allclose(hav, np.hypot(x, y), rtol=1e-10)
    # headings: nfair -> true -> nfair
    phi = rng.uniform(-np.pi, np.pi, 500)
    hdg = proj.heading_to_true(x, y, phi)
    assert np.all((hdg >= 0) & (hdg < 360))
    np.testing.assert_allclose(np.angle(np.exp(1j * (proj.heading_from_true(lat, lon, hdg) - phi))), 0, atol=1e-8)


def test_heading_conventions_at_the_reference():
    proj = Projection(52.0, 4.0)
    # nfair phi = 0 is east (+x), pi/2 north (+y); BlueSky headings are degrees clockwise from north
    np.testing.assert_allclose(proj.heading_to_true(np.zeros(4), np.zeros(4), np.array([0, np.pi / 2, np.pi, -np.pi / 2])),
                               [90.0, 0.0, 270.0, 180.0], atol=1e-7)
    # away from the reference, north in the plane is not true north (meridian convergence)
    hdg = proj.heading_to_true(np.array([200 * NM]), np.array([0.0]), np.array([np.pi / 2]))
    assert abs(hdg[0] - 360.0) > 1.0 or abs(hdg[0]) > 1.0


def test_projection_validation():
    with pytest.raises(ValueError, match="latitude"):
        Projection(89.0, 0.0)
    with pytest.raises(ValueError, match="longitude"):
        Projection(0.0, 200.0)


# --- round trips ------------------------------------------------------------------------------

@pytest.mark.parametrize("seed", [10000, 10001, 10002])
def test_roundtrip_random_atc(tmp_path, seed):
    sc = make_scenario("random_atc", np.random.default_rng(seed), n_aircraft=10, density=15.0)
    _assert_same_traffic(sc, _roundtrip(sc, tmp_path))


@pytest.mark.parametrize("ref", [(52.0, 4.0), (-45.0, 170.0), (0.0, -179.9)])
@pytest.mark.parametrize("area", [False, True])
def test_roundtrip_circle_any_reference(tmp_path, ref, area):
    sc = make_scenario("circle_atc", None, n_aircraft=12)
    _assert_same_traffic(sc, _roundtrip(sc, tmp_path, ref=ref, area=area))


def test_roundtrip_per_aircraft_zones(tmp_path):
    base = make_scenario("circle_atc", None, n_aircraft=6)
    data = base.to_dict()
    data["sep_h"] = [5 * NM, 5 * NM, 3 * NM, 5 * NM, 8 * NM, 5 * NM]
    data["sep_v"] = [1000 * FT] * 5 + [2000 * FT]
    data["lookahead"] = 420.0
    from nfair_env.scenarios import scenario_from_dict

    sc = scenario_from_dict(data)
    text = to_bluesky(sc)
    assert "ZONER 3.000000 AC002" in text and "ZONEDH 2000.0000 AC005" in text and "DTLOOK 420.0000" in text
    _assert_same_traffic(sc, _roundtrip(sc, tmp_path))


def test_roundtrip_types(tmp_path):
    pytest.importorskip("openap")
    sc = make_scenario("random_atc", np.random.default_rng(10003), n_aircraft=8,
                       fleet={"A320": 1, "B738": 1, "A359": 1, "E190": 1, "CRJ9": 1})
    text = to_bluesky(sc)
    for i, t in enumerate(sc.aircraft_type):
        assert f"CRE AC{i:03d},{t}," in text
    back = _roundtrip(sc, tmp_path, use_types=True)
    assert back.aircraft_type == sc.aircraft_type
    _assert_same_traffic(sc, back)
    for k in ("u_min", "u_max", "climb_limit", "descent_limit", "omega_max"):
        np.testing.assert_allclose(getattr(back.limits, k), getattr(sc.limits, k), rtol=1e-9)
    # without use_types: the generic jet's envelope, the CRE speed as u_desired
    generic = _roundtrip(sc, tmp_path)
    assert generic.aircraft_type is None
    np.testing.assert_allclose(generic.limits.u_desired, sc.limits.u_desired, atol=1e-4)


def test_export_units_and_syntax():
    sc = make_scenario("head_on_atc", np.random.default_rng(0))
    text = to_bluesky(sc, ref=(10.0, 20.0), default_type="b744")
    lines = [ln for ln in text.splitlines() if not ln.startswith("#")]
    assert all(ln.startswith(T0) for ln in lines)
    cre = [ln[len(T0):] for ln in lines if ln[len(T0):].startswith("CRE ")]
    assert len(cre) == 2
    acid, actype, lat, lon, hdg, alt, spd = cre[0][4:].split(",")
    assert acid == "AC000" and actype == "B744"
    assert float(alt) == pytest.approx(sc.start_pos[0, 2] / FT, abs=1e-3)  # feet
    # kt CAS: converting back at that altitude gives u_desired (m/s TAS)
    assert float(cas2tas(float(spd) * BS_KT, sc.start_pos[0, 2])) == pytest.approx(sc.limits.u_desired[0], abs=1e-4)
    assert f"ZONER {sc.sep_h[0] / NM:.6f}" in text and f"ZONEDH {sc.sep_v[0] / FT:.4f}" in text
    assert "CIRCLE NFAIRWS," in text and "AREA" not in text  # AREA only on request (BlueSky 1.1.1 bug)
    assert f"{T0}AREA NFAIRWS" in to_bluesky(sc, area=True)
    with pytest.raises(ValueError, match="units 'si'"):
        to_bluesky(make_scenario("paper5", np.random.default_rng(0)))


def test_cli_export_matches_env_draw(tmp_path):
    out = tmp_path / "atc5.scn"
    assert cli_main(["export-bluesky", "random_atc", "--seed", "10000", "--n-aircraft", "5", "--out", str(out)]) == 0
    from gymnasium.utils import seeding

    sc = make_scenario("random_atc", seeding.np_random(10000)[0], n_aircraft=5)
    _assert_same_traffic(sc, from_bluesky(out))
    assert cli_main(["export-bluesky", "paper5", "--out", str(tmp_path / "p.scn")]) == 2


# --- reading hand-written files ------------------------------------------------------------------

def _write(tmp_path, text, name="h.scn"):
    p = tmp_path / name
    p.write_text(text)
    return p


def test_reader_subset_hand_written(tmp_path):
    text = f"""# a BlueSky file written by hand
{T0}PAN 52 4
00:00:00>ZONER 5
{T0}ZONEDH 1000
{T0}DTLOOK 00:05:00
{T0}CRE KL1 B738 52.0 3.0 90 FL300 280
{T0}CRE KL2,A320,52.0,5.0,270,30000,M0.78
{T0}KL1 ADDWPT 52.0 3.5 FL300
{T0}ADDWPT KL1 52.0 5.0 FL310
{T0}DEST KL2 52.0 3.0
{T0}LNAV KL1 ON
{T0}ASAS ON
"""
    with pytest.warns(UserWarning, match=r"PAN \(line 2\).*ASAS \(line 12\)"):
        sc = from_bluesky(_write(tmp_path, text))
    assert sc.n_aircraft == 2 and sc.lookahead == 300.0 and sc.aircraft_type is None
    assert sc.start_pos[0, 2] == pytest.approx(30000 * FT) and sc.goal_pos[0, 2] == pytest.approx(31000 * FT)
    assert sc.goal_pos[1, 2] == pytest.approx(30000 * FT)  # DEST: the start altitude
    # the reference is the mean start position (52.0, 4.0): the two aircraft are symmetric in x
    assert sc.start_pos[0, 0] == pytest.approx(-sc.start_pos[1, 0], rel=1e-9)
    assert sc.start_pos[0, 1] == pytest.approx(sc.start_pos[1, 1], rel=1e-9)
    assert sc.limits.u_desired[0] == pytest.approx(float(cas2tas(280 * BS_KT, 30000 * FT)))
    assert sc.limits.u_desired[1] == pytest.approx(0.78 * 303.13, rel=1e-3)  # Mach 0.78 at FL300
    # headings: 90 deg true at 52N, 1 deg of longitude west of the reference -> nearly east
    assert abs(sc.start_heading[0]) < math.radians(1.0)
    # goal heading: the bearing of the last leg (waypoint 52.0N 3.5E -> goal), not of start -> goal
    wx, wy = Projection(52.0, 4.0).to_xy(52.0, 3.5)
    assert sc.goal_heading[0] == pytest.approx(math.atan2(sc.goal_pos[0, 1] - wy, sc.goal_pos[0, 0] - wx), abs=1e-12)
    assert sc.goal_heading[1] == pytest.approx(math.pi, abs=0.02)  # KL2 flies west
    assert sc.workspace.contains(sc.start_pos).all() and sc.workspace.contains(sc.goal_pos).all()
    assert np.all(sc.sep_h == 5 * NM) and np.all(sc.sep_v == 1000 * FT)


@pytest.mark.parametrize("line, msg", [
    ("CRE KL1 B738 52.0 3.0 90 FL300", r"h.scn:2: CRE: expected acid,type,lat,lon,hdg,alt,spd"),
    ("CRE KL1 B738 EHAM 3.0 90 FL300 280", r":2: CRE: latitude"),
    ("CRE KL1 B738 52.0 3.0 90 FLxyz 280", r":2: CRE: altitude"),
    ("CRE KL1 B738 52.0 3.0 90 FL300 fast", r":2: CRE: speed"),
    ("CRE KL1 B738 95.0 3.0 90 FL300 280", r":2: CRE: latitude must be in"),
    ("ADDWPT KL9 52.0 3.0", r":2: ADDWPT: unknown aircraft 'KL9'"),
    ("DEST KL0 EHAM", r":2: DEST: expected acid,lat,lon"),
    ("ZONER -1", r":2: ZONER: value must be > 0"),
    ("ZONER", r":2: ZONER: expected a value"),
    ("DTLOOK 1:2:3:4", r":2: DTLOOK: time"),
    ("00:01:00.00>CRE KL1 B738 52.0 3.0 90 FL300 280", r":2: CRE: at t = 60 s"),
    ("AREA NOSUCH", r":2: AREA: area 'NOSUCH' is not a CIRCLE"),
    ("CIRCLE WS 52 4", r":2: CIRCLE: expected name,lat,lon,radius"),
    ("CRE KL0 A320 52.1 4.0 0 FL300 280", r":2: CRE: aircraft 'KL0' already exists"),
])
def test_reader_errors_name_line_and_command(tmp_path, line, msg):
    head = f"{T0}CRE KL0 A320 52.0 4.0 0 FL300 280\n"
    tail = f"\n{T0}ADDWPT KL0 52.5 4.0\n"
    with pytest.raises(ValueError, match=msg):
        from_bluesky(_write(tmp_path, head + line + tail))


def test_reader_whole_file_errors(tmp_path):
    with pytest.raises(ValueError, match="no CRE"):
        from_bluesky(_write(tmp_path, f"{T0}ZONER 5\n"))
    with pytest.raises(ValueError, match=r":1: CRE: aircraft 'KL0' has no destination"):
        from_bluesky(_write(tmp_path, f"{T0}CRE KL0 A320 52.0 4.0 0 FL300 280\n"))
    # a speed outside the generic jet's envelope names the CRE line
    with pytest.raises(ValueError, match=r"CRE on line 2"):
        from_bluesky(_write(tmp_path, f"# x\n{T0}CRE KL0 A320 52.0 4.0 0 FL300 150\n{T0}ADDWPT KL0 52.5 4.0\n"))
    p = tmp_path / "bin.scn"
    p.write_bytes(b"\xff\xfe\x00")
    with pytest.raises(ValueError, match="not a text file"):
        from_bluesky(p)


def test_reader_area_circle_sets_reference_and_band(tmp_path):
    text = (f"{T0}CIRCLE WS,50.0,8.0,100,FL400,FL200\n{T0}AREA WS\n"
            f"{T0}CRE A1,A320,50.5,8.0,180,FL300,280\n{T0}ADDWPT A1,49.5,8.0,FL300\n")
    sc = from_bluesky(_write(tmp_path, text))
    assert sc.workspace.center == pytest.approx((0.0, 0.0, 0.0), abs=1e-6)
    assert sc.workspace.radius == pytest.approx(100 * NM)
    assert (sc.workspace.z_min, sc.workspace.z_max) == pytest.approx((20000 * FT, 40000 * FT))
    assert sc.start_pos[0, 0] == pytest.approx(0.0, abs=1e-6) and sc.start_pos[0, 1] > 0
    assert sc.start_heading[0] == pytest.approx(-math.pi / 2, abs=1e-9)  # due south
    # an explicit ref moves the origin
    sc2 = from_bluesky(_write(tmp_path, text), ref=(50.5, 8.0))
    assert np.hypot(*sc2.start_pos[0, :2]) == pytest.approx(0.0, abs=1e-6)


def test_large_file_reads(tmp_path):
    """A 2,000-aircraft grid round-trips (the start-collision check uses a k-d tree here)."""
    from nfair_env.scenarios.builder import build_scenario
    from nfair_env.scenarios.base import Workspace

    g = np.arange(50)
    xx, yy = np.meshgrid(g * 6 * NM, g[:40] * 6 * NM)
    start = np.stack([xx.ravel() - 147 * NM, yy.ravel() - 117 * NM, np.full(xx.size, 9144.0)], axis=-1)
    goal = start + np.array([0.0, 20 * NM, 0.0])
    sc = build_scenario("grid", start, goal, "si", Workspace("cylinder", (0, 0, 0), 260 * NM, 3048.0, 13716.0), 1000)
    back = _roundtrip(sc, tmp_path)
    assert back.n_aircraft == 2000
    _assert_same_traffic(sc, back)


@pytest.mark.parametrize("n", [40, 300])
def test_start_collision_named_for_small_and_large_n(n):
    """The start-collision check (a k-d tree, no N x N work) names the colliding pair at any N."""
    from nfair_env.scenarios.base import Workspace
    from nfair_env.scenarios.builder import build_scenario

    k = np.arange(n)
    start = np.stack([k * 6 * NM, np.zeros(n), np.full(n, 9144.0)], axis=-1)
    start[n - 1] = start[7] + [0.0, 100.0, 0.0]  # 100 m from aircraft 7: the collision spheres (2 x 250 ft) overlap
    start[n - 2] = start[3] + [0.0, 0.0, 120.0]  # and 120 m above aircraft 3: the first pair in row-major order
    goal = start + [0.0, 30 * NM, 0.0]
    ws = Workspace("cylinder", (0, 0, 0), n * 6 * NM + 50 * NM, 3048.0, 13716.0)
    with pytest.raises(ValueError, match=rf"aircraft 3 and {n - 2} start in collision \(distance 120 <="):
        build_scenario("c", start, goal, "si", ws, 100)


def test_reader_heading_only_traffic_with_route_length(tmp_path):
    """A BlueSky-style test file: heading-only traffic converging on a point, display and
    resolution commands, an AREA box (all ignored with one warning)."""
    lines = [f"{T0}AREA 4.0 4.0 -4.0 -4.0 0.0", f"{T0}PAN 0 0", f"{T0}ASAS ON", f"{T0}RESO MVP"]
    n = 6
    for k in range(n):
        brg = 360.0 * k / n  # start 40 NM from (0, 0) on bearing brg, heading back to the centre
        x, y = 40 * NM * math.sin(math.radians(brg)), 40 * NM * math.cos(math.radians(brg))
        lat, lon = Projection(0.0, 0.0).to_latlon(x, y)
        # radial lines of the projection are great circles: the heading towards the centre
        hdg = Projection(0.0, 0.0).heading_to_true(np.array([x]), np.array([y]), np.array([math.atan2(-y, -x)]))[0]
        lines.append(f"{T0}CRE T{k},B744,{float(lat):.9f},{float(lon):.9f},{hdg:.7f},FL200,300")
    p = _write(tmp_path, "\n".join(lines) + "\n")
    with pytest.warns(UserWarning), pytest.raises(ValueError, match=r":5: CRE: aircraft 'T0' has no destination"):
        from_bluesky(p)
    with pytest.warns(UserWarning, match=r"AREA box \(line 1.*PAN \(line 2\).*ASAS \(line 3\).*RESO \(line 4\)"):
        sc = from_bluesky(p, route_length=80 * NM, ref=(0.0, 0.0))
    # each goal is the antipodal start: 80 NM ahead on a great circle through the centre
    np.testing.assert_allclose(sc.goal_pos[:, :2], -sc.start_pos[:, :2], atol=1e-3)
    np.testing.assert_allclose(sc.goal_pos[:, 2], sc.start_pos[:, 2])
    with pytest.raises(ValueError, match="route_length"):
        from_bluesky(p, route_length=-1.0)
