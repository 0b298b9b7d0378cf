"""The simulated wind, one model step at a time: a steady wind from a compass
direction plus gusts, a first-order Gauss-Markov process (time constant 2 s,
std ``gust_m_s`` horizontally, a third of it vertically). apf-sim's vehicle
(SIM_WIND_*) and the offline loop's disturbances both step it."""

from __future__ import annotations

import math

import numpy as np

GUST_TAU_S = 2.0


def wind_step(gust_enu_m_s: np.ndarray, speed_m_s: float, from_deg: float, gust_m_s: float, dt_s: float,
              rng: np.random.Generator) -> tuple[np.ndarray | None, np.ndarray]:
    """(the wind now, ENU m/s, or None when calm; the gust state for the next step)."""
    if speed_m_s == 0 and gust_m_s == 0:
        return None, gust_enu_m_s
    frm = math.radians(from_deg)  # blows FROM this compass direction
    steady = np.array([-speed_m_s * math.sin(frm), -speed_m_s * math.cos(frm), 0.0])
    if gust_m_s > 0:
        a = math.exp(-dt_s / GUST_TAU_S)
        gust_enu_m_s = a * gust_enu_m_s + math.sqrt(1 - a * a) * gust_m_s * rng.normal(size=3) * (1, 1, 0.3)
    return steady + gust_enu_m_s, gust_enu_m_s
