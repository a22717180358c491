"""The one registry of reference policies by name (``nfair evaluate --policy``, residual and
schedule references, the scoreboard).

>>> from baselines.registry import make_reference_policy, REFERENCE_NAMES
>>> policy = make_reference_policy("mvp")
"""

from __future__ import annotations

from typing import Any, Callable


def _nf(law: str | None = None) -> Callable[[], Any]:
    def build():
        from baselines.nf import NFOptions, NFPolicy

        return NFPolicy() if law is None else NFPolicy(options=NFOptions(law=law))

    return build


def _nf_atc():
    from baselines.nf import nf_aircraft_atc

    return nf_aircraft_atc()


def _nf_radius(nm: float, name: str) -> Callable[[], Any]:
    def build():
        from baselines.nf import NFOptions, NFPolicy

        pol = NFPolicy(NFOptions(law="aircraft"), sensing_radius=nm * 1852.0)
        pol.name = name
        return pol

    return build


def _direct():
    from baselines.direct import DirectPolicy

    return DirectPolicy()


def _mvp(method: str, bluesky_compat: bool = False) -> Callable[[], Any]:
    def build():
        from baselines.mvp import MVPOptions, MVPPolicy

        name = ("mvp" if method == "horizontal" else "mvp-3d") + ("-bluesky" if bluesky_compat else "")
        return MVPPolicy(MVPOptions(method=method, bluesky_compat=bluesky_compat), name=name)

    return build


#: name -> (factory, one-line description)
REFERENCE_POLICIES: dict[str, tuple[Callable[[], Any], str]] = {
    "nf": (_nf(), "NF, the paper's faithful law"),
    "nf-forward": (_nf("forward"), "NF, forward variant"),
    "nf-aircraft": (_nf("aircraft"), "NF for aircraft (turn to descend, no reversing)"),
    "nf-aircraft-atc": (_nf_atc, "NF for aircraft, ATC preset (d_s = 20 NM)"),
    "nf-aircraft-d10": (_nf_radius(10.0, "nf_aircraft_d10"),
                        "NF for aircraft, d_s = 10 NM (the best fixed d_s with 0 LoS on atc5-val among 6, 7, 8, 10, "
                        "14, 20 NM; what the learned d_s schedule converged to)"),
    "direct": (_direct, "direct to goal, no avoidance"),
    "mvp": (_mvp("horizontal"), "MVP, BlueSky-equivalent (horizontal)"),
    "mvp-3d": (_mvp("3d"), "MVP 3D"),
    "mvp-bluesky": (_mvp("horizontal", True), "MVP with BlueSky 1.1.1's policy quirks (boundary conflicts, #345)"),
    "mvp-3d-bluesky": (_mvp("3d", True), "MVP 3D with BlueSky 1.1.1's quirks (#345, #660, #661)"),
}
REFERENCE_NAMES: tuple[str, ...] = tuple(REFERENCE_POLICIES)


def make_reference_policy(name: str) -> Any:
    """A fresh instance of the reference policy ``name`` (ValueError listing the names)."""
    try:
        factory = REFERENCE_POLICIES[name][0]
    except (KeyError, TypeError):
        raise ValueError(f"unknown reference policy {name!r}; available: {', '.join(REFERENCE_NAMES)}") from None
    return factory()
