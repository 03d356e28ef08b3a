"""The only place where file/report units (mm, deg, N/mm) meet the internal SI units."""

from __future__ import annotations

import numpy as np

MM = 1e-3  #: one millimetre in metres
DEG = np.pi / 180.0  #: one degree in radians


def mm_to_m(value):
    return np.asarray(value, dtype=float) * MM


def m_to_mm(value):
    return np.asarray(value, dtype=float) / MM


def deg_to_rad(value):
    return np.asarray(value, dtype=float) * DEG


def rad_to_deg(value):
    return np.asarray(value, dtype=float) / DEG


def n_per_mm_to_n_per_m(value):
    """Translational stiffness N/mm -> N/m."""
    return np.asarray(value, dtype=float) * 1e3


def nmm_per_rad_to_nm_per_rad(value):
    """Rotational stiffness N·mm/rad -> N·m/rad."""
    return np.asarray(value, dtype=float) * 1e-3


def n_per_mm2_to_n_per_m2(value):
    """Cutting coefficient N/mm² -> N/m²."""
    return np.asarray(value, dtype=float) * 1e6
