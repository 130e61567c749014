"""WCSPH: the Tait equation of state (Becker & Teschner 2007, Eq. 6 there)."""

import warp as wp


@wp.struct
class TaitParams:
    stiffness: float  # B = rho0 c^2 / gamma [Pa]
    exponent: float  # gamma
    rest_density: float
    background_pressure: float  # [Pa]
    clamp_negative: int  # 1: p = max(p, 0)


@wp.kernel
def tait_pressure(rho: wp.array(dtype=float), tp: TaitParams, pressure: wp.array(dtype=float)):
    """p = B ((rho / rho0)^gamma - 1) + p_background."""
    i = wp.tid()
    pr = tp.stiffness * (wp.pow(rho[i] / tp.rest_density, tp.exponent) - 1.0)
    if tp.clamp_negative != 0:
        pr = wp.max(pr, 0.0)
    pressure[i] = pr + tp.background_pressure


def tait_params(*, rest_density: float, speed_of_sound: float, exponent: float, background_pressure: float, clamp_negative: bool) -> TaitParams:
    tp = TaitParams()
    tp.stiffness = rest_density * speed_of_sound**2 / exponent
    tp.exponent = exponent
    tp.rest_density = rest_density
    tp.background_pressure = background_pressure
    tp.clamp_negative = 1 if clamp_negative else 0
    return tp
