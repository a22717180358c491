"""Aircraft types: per-type performance limits from OpenAP's kinematic model (WRAP).

Without a type, an ATC-unit aircraft is nfair's generic jet (``scenarios.defaults.ATC``:
180-260 m/s, u_d = 230 m/s, climb <= 3 deg, descent >= -4 deg, 3 deg/s). A scenario may name
an ICAO type per aircraft (``Scenario.aircraft_type``); its limits are then derived here
from WRAP, the kinematic model of OpenAP (Sun, Ellerbroek & Hoekstra, "WRAP: An open-source
kinematic aircraft performance model", Transportation Research Part C 98 (2019) 118-138;
Sun, Hoekstra & Ellerbroek, "OpenAP: An open-source aircraft performance model for air
transportation studies and simulations", Aerospace 7(8) (2020) 104), fitted to ADS-B
flight data. WRAP gives, per type and flight phase, a distribution of each parameter with a
``default`` value and a ``minimum``-``maximum`` range.

Derivation, per aircraft, at the midpoint ``h`` of its altitude band
``[min(z_start, z_goal), max(z_start, z_goal)]`` (ISA atmosphere, :mod:`nfair_env.atmosphere`):

* regime: at or above the type's climb CAS-to-Mach crossover altitude (WRAP
  ``cl_h_mach_const`` default) the aircraft flies Mach; below it, CAS.
* speed envelope (u_min, u_d, u_max): WRAP's mean cruise Mach M (``cr_v_mach_mean``
  minimum, default, maximum) as TAS, u = M a(h), in the Mach regime; in the CAS regime the
  aircraft holds the CAS that M gives at the crossover altitude h_x,
  u = TAS(CAS(M a(h_x), h_x), h), so the envelope is continuous at h_x. Ground speed = TAS
  (no wind).
* climb limit alpha_C = atan(vs_C / u_d), vs_C = WRAP's ``maximum`` mean climb rate of the
  regime: constant-Mach climb (``cl_vs_avg_mach_const``) or constant-CAS climb
  (``cl_vs_avg_cas_const``).
* descent limit alpha_D = atan(vs_D / u_d), vs_D = WRAP's ``minimum`` (steepest) mean
  descent rate: constant-Mach descent (``de_vs_avg_mach_const``) at or above the descent
  Mach-to-CAS crossover (``de_h_mach_const`` default), else constant-CAS descent
  (``de_vs_avg_cas_const``).
* turn rate: the standard-rate (rate-one) turn, 3 deg/s (ICAO Doc 8168), for every type.
* collision radius: the frame default (250 ft).

The band's top must not exceed the type's WRAP maximum cruise altitude (``cr_h_max``
maximum), else ``ValueError``. The speed of sound varies by about 1.1% over +/-2000 ft at
FL300; the limits are constants per aircraft (evaluated at the band midpoint), as model (1)
takes them.

``openap`` is an optional dependency (``pip install -e ".[aircraft]"`` from a clone); everything in
this module except :func:`type_performance` / :func:`type_limits` works without it, and
those raise a ``ValueError`` (:class:`nfair_env.validation.InputError`) naming the extra
when it is missing. OpenAP's synonym table maps types without their own WRAP model to a
similar one (e.g. A359 -> B789, CRJ9 -> E190); :attr:`TypePerformance.wrap_model` records
which model was used.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import Any, Mapping, Sequence

import numpy as np

from .atmosphere import cas2tas, speed_of_sound, tas2cas
from .validation import InputError

EXTRA_HINT = 'pip install -e ".[aircraft]"'
#: Standard-rate turn, rad/s.
STANDARD_RATE = 3.0 * math.pi / 180.0
KM = 1000.0


@dataclass(frozen=True)
class TypePerformance:
    """WRAP numbers of one type used by the derivation (SI: m, m/s; Mach dimensionless).

    Attributes:
        type: the ICAO type asked for (upper case). wrap_model: the WRAP model used (upper
            case; differs from ``type`` where OpenAP's synonym table maps it).
        mach_min, mach_default, mach_max: mean cruise Mach range.
        climb_crossover: climb CAS-to-Mach crossover altitude, m.
        descent_crossover: descent Mach-to-CAS crossover altitude, m.
        climb_vs_mach, climb_vs_cas: maximum mean climb rates (constant Mach / CAS), m/s, > 0.
        descent_vs_mach, descent_vs_cas: minimum (steepest) mean descent rates, m/s, < 0.
        ceiling: maximum cruise altitude (WRAP ``cr_h_max`` maximum), m.
    """

    type: str
    wrap_model: str
    mach_min: float
    mach_default: float
    mach_max: float
    climb_crossover: float
    descent_crossover: float
    climb_vs_mach: float
    climb_vs_cas: float
    descent_vs_mach: float
    descent_vs_cas: float
    ceiling: float


def _openap():
    try:
        import openap  # noqa: F401
        from openap import WRAP
    except ImportError as exc:
        raise InputError("aircraft_type",
                         f"aircraft types need the optional OpenAP package: {EXTRA_HINT} ({exc})") from exc
    return WRAP


@functools.lru_cache(maxsize=None)
def type_performance(actype: str) -> TypePerformance:
    """The WRAP numbers of ``actype`` (an ICAO type designator, case-insensitive), cached.

    Raises:
        ValueError: openap is not installed (naming the extra), or OpenAP has no model for
            the type (listing the ones it has).
    """
    if not isinstance(actype, str) or not actype.strip():
        raise InputError("aircraft_type", f"aircraft_type must be a non-empty ICAO type string, got {actype!r}")
    wrap_cls = _openap()
    try:
        w = wrap_cls(actype.strip())
    except ValueError as exc:
        raise InputError("aircraft_type", f"aircraft_type {actype!r}: OpenAP has no kinematic (WRAP) model for it; "
                         f"available: {available_types()}") from exc
    km = lambda v: float(v) * KM  # noqa: E731
    return TypePerformance(
        type=actype.strip().upper(),
        wrap_model=w.ac.upper(),
        mach_min=float(w.cruise_mach()["minimum"]),
        mach_default=float(w.cruise_mach()["default"]),
        mach_max=float(w.cruise_mach()["maximum"]),
        climb_crossover=km(w.climb_cross_alt_conmach()["default"]),
        descent_crossover=km(w.descent_cross_alt_conmach()["default"]),
        climb_vs_mach=float(w.climb_vs_conmach()["maximum"]),
        climb_vs_cas=float(w.climb_vs_concas()["maximum"]),
        descent_vs_mach=float(w.descent_vs_conmach()["minimum"]),
        descent_vs_cas=float(w.descent_vs_concas()["minimum"]),
        ceiling=km(w.cruise_max_alt()["maximum"]),
    )


def available_types() -> list[str]:
    """ICAO types OpenAP's WRAP covers (own models and synonyms), upper case; needs openap."""
    _openap()
    import glob
    import os

    import openap.kinematic as kin

    own = {os.path.basename(p)[:-4].upper() for p in glob.glob(os.path.join(kin.dir_wrap, "*.txt"))}
    syn = {str(s).upper() for s in kin.wrap_synonym["orig"]}
    return sorted(own | syn)


def type_limits(types: Sequence[str], z_low: np.ndarray, z_high: np.ndarray) -> dict[str, np.ndarray]:
    """Derived limits of M typed aircraft (see the module docstring for the derivation).

    Args:
        types: (M,) ICAO types. z_low, z_high: (M,) altitude band of each aircraft, m.

    Returns:
        dict of (M,) float64 arrays: u_min, u_desired, u_max (m/s), climb_limit,
        descent_limit (rad), omega_max (rad/s).

    Raises:
        ValueError: openap missing, unknown type, or a band above the type's ceiling.
    """
    z_low = np.asarray(z_low, dtype=np.float64)
    z_high = np.asarray(z_high, dtype=np.float64)
    m = len(types)
    out = {k: np.empty(m) for k in ("u_min", "u_desired", "u_max", "climb_limit", "descent_limit", "omega_max")}
    h = 0.5 * (z_low + z_high)
    names = np.asarray([str(t).upper() for t in types])
    for t in np.unique(names):  # one pass per distinct type (a fleet has a handful)
        idx = np.flatnonzero(names == t)
        p = type_performance(str(t))
        hi = h[idx]
        too_high = z_high[idx] > p.ceiling
        if np.any(too_high):
            k = int(idx[np.flatnonzero(too_high)[0]])
            raise InputError("aircraft_type", f"aircraft_type {t}: altitude {z_high[k]:.0f} m is above the type's "
                                              f"WRAP maximum cruise altitude {p.ceiling:.0f} m")
        mach_regime = hi >= p.climb_crossover
        a = speed_of_sound(hi)
        a_x = speed_of_sound(p.climb_crossover)
        for key, mach in (("u_min", p.mach_min), ("u_desired", p.mach_default), ("u_max", p.mach_max)):
            cas_x = tas2cas(mach * a_x, p.climb_crossover)  # the CAS held below the crossover
            out[key][idx] = np.where(mach_regime, mach * a, cas2tas(cas_x, hi))
        vs_c = np.where(mach_regime, p.climb_vs_mach, p.climb_vs_cas)
        vs_d = np.where(hi >= p.descent_crossover, p.descent_vs_mach, p.descent_vs_cas)
        out["climb_limit"][idx] = np.arctan(vs_c / out["u_desired"][idx])
        out["descent_limit"][idx] = np.arctan(vs_d / out["u_desired"][idx])
        out["omega_max"][idx] = STANDARD_RATE
    return out


def normalise_types(aircraft_type: Any, n: int) -> tuple[str | None, ...] | None:
    """Validate ``aircraft_type`` (None, one string for all, or N strings/None) -> N-tuple or None.

    Types are upper-cased; an all-None tuple becomes None (the generic jet for everyone).
    Does not need openap (names are checked against OpenAP when limits are derived).

    Raises:
        ValueError: wrong length or an entry that is not a non-empty string or None.
    """
    if aircraft_type is None:
        return None
    if isinstance(aircraft_type, str):
        aircraft_type = [aircraft_type] * n
    try:
        seq = list(aircraft_type)
    except TypeError:
        raise InputError("aircraft_type", f"aircraft_type must be None, a type string or a list of N = {n}, "
                                          f"got {aircraft_type!r}") from None
    if len(seq) != n:
        raise InputError("aircraft_type", f"aircraft_type must have N = {n} entries (a type string or null each), "
                                          f"got {len(seq)}")
    out: list[str | None] = []
    for i, t in enumerate(seq):
        if t is None:
            out.append(None)
        elif isinstance(t, str) and t.strip():
            out.append(t.strip().upper())
        else:
            raise InputError("aircraft_type", f"aircraft_type[{i}] must be an ICAO type string or null, got {t!r}")
    return None if all(t is None for t in out) else tuple(out)


@dataclass(frozen=True)
class Fleet:
    """A fleet mix: ICAO types and their probabilities (weights normalised to sum 1).

    Build with :meth:`parse` from a type string, a ``{type: weight}`` mapping or a
    sequence of ``(type, weight)`` pairs.
    """

    types: tuple[str, ...]
    probs: tuple[float, ...]

    @classmethod
    def parse(cls, fleet: Any) -> "Fleet":
        """Validate a ``fleet`` option. Raises ValueError naming the bad entry."""
        if isinstance(fleet, Fleet):
            return fleet
        if isinstance(fleet, str):
            items = [(fleet, 1.0)]
        elif isinstance(fleet, Mapping):
            items = list(fleet.items())
        else:
            try:
                items = [tuple(p) for p in fleet]
            except TypeError:
                raise InputError("fleet", f"fleet must be a type string, a {{type: weight}} mapping or "
                                          f"(type, weight) pairs, got {fleet!r}") from None
        if not items:
            raise InputError("fleet", "fleet must name at least one aircraft type")
        types, weights = [], []
        for item in items:
            if len(item) != 2:
                raise InputError("fleet", f"fleet entries must be (type, weight) pairs, got {item!r}")
            t, w = item
            if not (isinstance(t, str) and t.strip()):
                raise InputError("fleet", f"fleet: type must be a non-empty string, got {t!r}")
            try:
                w = float(w)
            except (TypeError, ValueError):
                raise InputError("fleet", f"fleet: weight of {t!r} must be a number, got {w!r}") from None
            if not (math.isfinite(w) and w > 0):
                raise InputError("fleet", f"fleet: weight of {t!r} must be finite and > 0, got {w!r}")
            types.append(t.strip().upper())
            weights.append(w)
        if len(set(types)) != len(types):
            raise InputError("fleet", f"fleet: duplicate types in {types}")
        total = sum(weights)
        return cls(tuple(types), tuple(w / total for w in weights))

    def draw(self, n: int, rng: np.random.Generator | None) -> tuple[str, ...]:
        """N types drawn i.i.d. with the fleet's probabilities from ``rng``.

        A single-type fleet needs no draw (and consumes no random numbers).
        """
        if len(self.types) == 1:
            return (self.types[0],) * n
        if rng is None:
            raise InputError("fleet", "a fleet with several types needs the scenario's rng to draw from")
        idx = rng.choice(len(self.types), size=n, p=np.asarray(self.probs))
        return tuple(self.types[int(k)] for k in idx)


__all__ = ["EXTRA_HINT", "STANDARD_RATE", "Fleet", "TypePerformance", "available_types", "normalise_types",
           "type_limits", "type_performance"]
