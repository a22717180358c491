"""Load exported .scn files in BlueSky itself (headless) and check the initial states.

Skipped unless ``bluesky`` (the ``bluesky-simulator`` package) is importable. BlueSky
pins an older numpy on some versions, so it usually lives in its own venv::

    python3 -m venv /tmp/venv-bluesky
    /tmp/venv-bluesky/bin/pip install bluesky-simulator "numpy<2.4" gymnasium pettingzoo matplotlib tqdm pytest
    PYTHONPATH=$PWD /tmp/venv-bluesky/bin/python -m pytest -q tests/test_bluesky_sim.py

(first run: BlueSky builds its navigation-database cache, ~10 s).
"""

from __future__ import annotations

import numpy as np
import pytest

bs = pytest.importorskip("bluesky")

from nfair_env.scenarios import from_bluesky, make_scenario, to_bluesky  # noqa: E402
from nfair_env.scenarios.bluesky import Projection  # noqa: E402


@pytest.fixture(scope="module")
def sim(tmp_path_factory):
    wd = tmp_path_factory.mktemp("bluesky_workdir")
    bs.init(mode="sim", detached=True, workdir=str(wd))
    return bs


def _load(sim, path):
    sim.stack.stack(f"IC {path}")
    for _ in range(3):  # IC, then the t = 0 commands; no integration step
        sim.stack.process()
    assert sim.sim.simt == 0.0
    return sim.traf


@pytest.mark.parametrize("fleet, area", [(None, False), ({"A320": 1, "B738": 1, "A359": 1, "E190": 1, "CRJ9": 1}, True)])
def test_bluesky_initial_state_matches_nfair(sim, tmp_path, fleet, area):
    kw = {"fleet": fleet} if fleet else {}
    sc = make_scenario("random_atc", np.random.default_rng(10000), n_aircraft=10, density=15.0, **kw)
    ref = (47.5, 11.0)
    path = tmp_path / "atc10.scn"
    to_bluesky(sc, path, ref=ref, area=area)
    traf = _load(sim, path)
    n = sc.n_aircraft
    assert traf.ntraf == n
    assert list(traf.id) == [f"AC{i:03d}" for i in range(n)]
    assert list(traf.type) == list(sc.aircraft_type or ["A320"] * n)
    proj = Projection(*ref)
    x, y = proj.to_xy(np.asarray(traf.lat), np.asarray(traf.lon))
    np.testing.assert_allclose(np.c_[x, y], sc.start_pos[:, :2], atol=1e-3)  # metres
    np.testing.assert_allclose(traf.alt, sc.start_pos[:, 2], atol=1e-6)
    hdg = proj.heading_to_true(sc.start_pos[:, 0], sc.start_pos[:, 1], sc.start_heading)
    np.testing.assert_allclose(np.angle(np.exp(1j * np.radians(np.asarray(traf.hdg) - hdg))), 0, atol=1e-8)
    # BlueSky's CAS -> TAS at the start altitude gives back nfair's desired speed
    np.testing.assert_allclose(traf.tas, sc.limits.u_desired, atol=1e-3)
    np.testing.assert_allclose(traf.cd.rpz, sc.sep_h, rtol=1e-9)
    np.testing.assert_allclose(traf.cd.hpz, sc.sep_v, rtol=1e-9)
    np.testing.assert_allclose(traf.cd.dtlookahead, sc.lookahead, rtol=1e-9)
    for i in range(n):
        rte = traf.ap.route[i]
        gx, gy = proj.to_xy(rte.wplat[-1], rte.wplon[-1])
        np.testing.assert_allclose([gx, gy, rte.wpalt[-1]], sc.goal_pos[i], atol=1e-3)
    assert bool(np.all(traf.swlnav)) and bool(np.all(traf.swvnav))
    from bluesky.tools import areafilter

    shape = areafilter.basic_shapes["NFAIRWS"]
    assert (shape.clat, shape.clon) == pytest.approx(ref) and shape.r == pytest.approx(sc.workspace.radius / 1852.0)
    assert (shape.bottom, shape.top) == pytest.approx((sc.workspace.z_min, sc.workspace.z_max))
    assert ("NFAIRWS" in areafilter.basic_shapes) and (sim.traf.ntraf == n)
    # and nfair reads the file back to the same traffic
    back = from_bluesky(path, use_types=fleet is not None)
    np.testing.assert_allclose(back.start_pos, sc.start_pos, atol=1e-3)


def test_bluesky_flies_nfair_straight_lines(sim, tmp_path):
    """60 s of BlueSky flight (LNAV to the goal, no resolution) stays on nfair's straight line.

    nfair's plane is BlueSky's sphere seen from the reference, and BlueSky integrates on
    that sphere, so a level aircraft at u_d is where nfair's straight flight puts it.
    (Without AREA: BlueSky 1.1.1's AREA on a CIRCLE raises at the first step.)
    """
    sc = make_scenario("random_atc", np.random.default_rng(10000), n_aircraft=5)
    path = tmp_path / "fly.scn"
    to_bluesky(sc, path)
    traf = _load(sim, path)
    for _ in range(2000):  # bounded: 60 s at BlueSky's default 0.05 s step is 1200 steps
        if sim.sim.simt >= 60.0:
            break
        sim.sim.step()
    t = sim.sim.simt
    assert t == pytest.approx(60.0)
    x, y = Projection(52.0, 4.0).to_xy(np.asarray(traf.lat), np.asarray(traf.lon))
    xs = sc.start_pos[:, 0] + sc.limits.u_desired * t * np.cos(sc.start_heading)
    ys = sc.start_pos[:, 1] + sc.limits.u_desired * t * np.sin(sc.start_heading)
    assert np.hypot(x - xs, y - ys).max() < 2.0  # metres, after 13.8 km of flight
    np.testing.assert_allclose(traf.tas, sc.limits.u_desired, atol=1e-3)


def test_distances_agree_with_bluesky_geodesy(sim):
    """nfair's planar distances against BlueSky's qdrdist (WGS'84 local radius) over a workspace."""
    from bluesky.tools import geo

    proj = Projection(52.0, 4.0)
    rng = np.random.default_rng(1)
    r = 160 * 1852.0 * np.sqrt(rng.uniform(0, 1, 400))
    a = rng.uniform(0, 2 * np.pi, 400)
    x, y = r * np.cos(a), r * np.sin(a)
    lat, lon = proj.to_latlon(x, y)
    i, j = np.triu_indices(400, 1)
    _, d_nm = geo.qdrdist(lat[i], lon[i], lat[j], lon[j])
    d_bs = np.asarray(d_nm) * 1852.0
    d_nf = np.hypot(x[i] - x[j], y[i] - y[j])
    rel = np.abs(d_nf - d_bs) / np.maximum(d_bs, 1.0)
    # WGS'84's local radius at 52N (~6.365e6 m) vs the sphere (6.371e6 m) plus the projection's stretch
    assert rel.max() < 3e-3
