"""The paper's Coulomb-wedge rim model: the upper (arrest) threshold of the stability diagram.

A slider of transverse length L sunk to depth h = beta P / (rho g) pushes a rim whose drag is
F_d = (rho g h^2 L / 2) cos(theta) f(mu, xi), with mu = tan(theta_a) and xi = tan(theta):

    f(mu, xi) = (1 + mu xi) / (1 - mu^2 - 4 mu t_m),
    t_m = [sqrt(2 mu (mu - xi) (1 + mu^2) (1 - mu xi)) - 2 mu (mu - xi)] / (2 mu (1 + mu xi)).

The slider is arrested when F_d exceeds the down-slope weight, which the paper writes as
P* > 2 (L/d) cos(theta) sin(theta) / (beta^2 f(mu, xi)) with beta = 0.8 (formula as published).
"""

from __future__ import annotations

import math

BETA = 0.8


def t_m(mu: float, xi: float) -> float:
    root = math.sqrt(2 * mu * (mu - xi) * (1 + mu**2) * (1 - mu * xi))
    return (root - 2 * mu * (mu - xi)) / (2 * mu * (1 + mu * xi))


def wedge_factor(mu: float, xi: float) -> float:
    """f(mu, xi); needs 0 <= xi <= mu (a slope below the avalanche angle)."""
    if not 0.0 <= xi <= mu:
        raise ValueError(f"xi = tan(theta) = {xi} must lie in [0, mu = {mu}]")
    return (1 + mu * xi) / (1 - mu**2 - 4 * mu * t_m(mu, xi))


def arrest_p_star(theta_deg: float, theta_a_deg: float, l_over_d: float,
                  beta: float = BETA) -> float:
    """The P* above which the rim stops the slider."""
    th = math.radians(theta_deg)
    f = wedge_factor(math.tan(math.radians(theta_a_deg)), math.tan(th))
    return 2 * l_over_d * math.cos(th) * math.sin(th) / (beta**2 * f)
