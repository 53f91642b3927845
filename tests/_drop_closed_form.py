"""Closed-form impact of a mass on a linear spring-damper tire: the drop tests' linear-limit reference."""

import numpy as np


def closed_form_peak(m, k, c, g, v0):
    """Peak tire force of m x'' + c x' + k x = m g, x(0) = 0, x'(0) = v0 (x: penetration), F = k x + c x'."""
    wn = np.sqrt(k / m)
    z = c / (2 * np.sqrt(k * m))
    wd = wn * np.sqrt(1 - z**2)
    xs = m * g / k
    t = np.linspace(0, np.pi / wd, 2_000_001)
    a = -xs
    b = (v0 + z * wn * a) / wd
    env = np.exp(-z * wn * t)
    x = xs + env * (a * np.cos(wd * t) + b * np.sin(wd * t))
    xd = env * ((-z * wn * a + wd * b) * np.cos(wd * t) + (-z * wn * b - wd * a) * np.sin(wd * t))
    return np.max(k * x + c * xd)
