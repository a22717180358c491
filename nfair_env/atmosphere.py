"""International Standard Atmosphere (ISA, no temperature offset) and airspeed conversions.

Troposphere (lapse rate -6.5 K/km) up to 11 km and the isothermal lower stratosphere
(216.65 K) above, with the constants and the closed-form density of BlueSky's
``bluesky.tools.aero.vatmos`` and OpenAP's ``openap.aero.atmos`` (both implement ICAO Doc
7488's ISA the same way; valid to about 20 km). The CAS <-> TAS conversions are the
compressible (isentropic) relations used by both (``vcas2tas`` / ``vtas2cas``). All inputs
and outputs are SI (m, m/s, K, Pa, kg/m^3) and broadcast as numpy arrays. Needs only numpy,
so the interchange and the aircraft-type code share it without optional packages.
"""

from __future__ import annotations

import numpy as np

R_AIR = 287.05287  #: specific gas constant of air, J/(kg K)
GAMMA = 1.40  #: ratio of specific heats
T0 = 288.15  #: sea-level temperature, K
P0 = 101325.0  #: sea-level pressure, Pa
RHO0 = 1.225  #: sea-level density, kg/m^3
LAPSE = -0.0065  #: tropospheric temperature gradient, K/m
H_TROPOPAUSE = 11000.0  #: m
T_STRAT = 216.65  #: lower-stratosphere temperature, K


def atmos(h: np.ndarray | float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """ISA pressure, density and temperature at geopotential altitude ``h``.

    Args:
        h: altitude, m (any shape).

    Returns:
        (p, rho, T): Pa, kg/m^3, K, each of h's shape.
    """
    h = np.asarray(h, dtype=np.float64)
    t = np.maximum(T0 + LAPSE * h, T_STRAT)
    rho_trop = RHO0 * (t / T0) ** 4.256848030018761  # exponent -g0 / (R beta) - 1
    rho = rho_trop * np.exp(-np.maximum(0.0, h - H_TROPOPAUSE) / 6341.552161)  # R T_strat / g0
    return rho * R_AIR * t, rho, t


def speed_of_sound(h: np.ndarray | float) -> np.ndarray:
    """ISA speed of sound a(h) = sqrt(gamma R T(h)), m/s."""
    return np.sqrt(GAMMA * R_AIR * atmos(h)[2])


def cas2tas(cas: np.ndarray | float, h: np.ndarray | float) -> np.ndarray:
    """Calibrated -> true airspeed (m/s) at altitude h (m), compressible flow."""
    p, rho, _ = atmos(h)
    cas = np.asarray(cas, dtype=np.float64)
    qdyn = P0 * ((1.0 + RHO0 * cas * cas / (7.0 * P0)) ** 3.5 - 1.0)
    return np.sqrt(7.0 * p / rho * ((1.0 + qdyn / p) ** (2.0 / 7.0) - 1.0))


def tas2cas(tas: np.ndarray | float, h: np.ndarray | float) -> np.ndarray:
    """True -> calibrated airspeed (m/s) at altitude h (m), compressible flow."""
    p, rho, _ = atmos(h)
    tas = np.asarray(tas, dtype=np.float64)
    qdyn = p * ((1.0 + rho * tas * tas / (7.0 * p)) ** 3.5 - 1.0)
    return np.sqrt(7.0 * P0 / RHO0 * ((qdyn / P0 + 1.0) ** (2.0 / 7.0) - 1.0))


def mach2tas(mach: np.ndarray | float, h: np.ndarray | float) -> np.ndarray:
    """Mach number -> true airspeed (m/s) at altitude h (m)."""
    return np.asarray(mach, dtype=np.float64) * speed_of_sound(h)


def tas2mach(tas: np.ndarray | float, h: np.ndarray | float) -> np.ndarray:
    """True airspeed (m/s) -> Mach number at altitude h (m)."""
    return np.asarray(tas, dtype=np.float64) / speed_of_sound(h)
