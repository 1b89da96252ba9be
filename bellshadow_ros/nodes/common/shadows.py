"""Conversions of the shadow messages: BellShadow from a core shadow, ComputeShadow requests."""

from __future__ import annotations

import array
import math

import numpy as np

from bellshadow_msgs.msg import BellShadow

from ...core.shadow.result import Shadow
from .convert import EARTH_FRAME, time_msg


def _f64(x) -> array.array:
    """A float64[] field from an array, by one copy of its bytes (not one Python float per
    element)."""
    a = array.array("d")
    a.frombytes(np.ascontiguousarray(x, dtype=np.float64).tobytes())
    return a


def _i32(x) -> array.array:
    a = array.array("i")
    a.frombytes(np.ascontiguousarray(x, dtype=np.int32).tobytes())
    return a


def shadow_msg(s: Shadow) -> BellShadow:
    """BellShadow message of a core :class:`~...core.shadow.result.Shadow`."""
    p = s.params
    msg = BellShadow()
    msg.header.stamp = time_msg(s.unix_ns)
    msg.header.frame_id = EARTH_FRAME
    msg.scenario = s.scenario
    msg.satellite_ids = list(s.satellite_ids)
    if s.reference is not None:
        msg.reference_id = s.reference[0]
        msg.reference_latitude_deg, msg.reference_longitude_deg = s.reference[1], s.reference[2]
    else:
        msg.reference_latitude_deg = msg.reference_longitude_deg = float("nan")
    msg.grid_kind = s.grid.kind
    msg.grid_step_deg = float(s.grid.step_deg)
    msg.latitude_deg = _f64(s.latitude_deg)
    msg.longitude_deg = _f64(s.longitude_deg)
    msg.cell_area_m2 = _f64(s.cell_area_m2)
    msg.s_mean = _f64(s.s_mean)
    msg.s_sigma = _f64(s.s_sigma)
    msg.visible = [True] * s.cells.size
    msg.in_shadow = s.passed.astype(bool).tolist()
    msg.n_sigma = float(p.n_sigma)      # the scenario's (ShadowParams.for_scenario)
    msg.n_runs = int(p.n_runs)
    msg.t_acq_s = float(p.t_acq_s)
    msg.visibility_area_m2 = s.visibility_area_m2
    msg.shadow_area_m2 = s.shadow_area_m2
    msg.subsatellite_latitude_deg, msg.subsatellite_longitude_deg = map(float, s.subsatellite_deg)
    msg.qber = _f64(s.qber)
    msg.n_undefined_runs = _i32(s.n_undefined)
    msg.t_bin_s = _f64([] if s.t_bin_s is None else s.t_bin_s)
    msg.shadow_fraction = s.fraction
    msg.edge_density = s.edge_density
    msg.accidental_model = p.accidental_model
    msg.swap_probability = float(p.swap_probability)
    msg.engine = p.engine
    if s.pass_probability is not None:
        msg.pass_probability = _f64(s.pass_probability)
    msg.expected_shadow_area_m2 = s.expected_shadow_area_m2
    msg.expected_shadow_area_sd_m2 = s.expected_shadow_area_sd_m2
    return msg


#: ComputeShadow request fields that override a parameter, and the value meaning "not given".
_OVERRIDES = (("t_acq_s", -1.0), ("n_sigma", -1.0), ("background_rate_hz", -1.0),
              ("dark_count_rate_hz", -1.0), ("swap_probability", -1.0), ("n_runs", 0),
              ("accidental_model", ""))


def request_overrides(request) -> dict:
    """The parameters a ComputeShadow request overrides, by name (fields left at their
    "not given" value are left out: negative numbers, ``n_runs`` 0, an empty model).  Values
    are checked by the core (:meth:`~...core.shadow.params.ShadowParams.overridden`); here
    only that numbers are finite."""
    out = {}
    for name, unset in _OVERRIDES:
        value = getattr(request, name)
        if isinstance(unset, float):
            if not math.isfinite(value):
                raise ValueError(f"{name}: {value!r} is not a finite number")
            if value >= 0:
                out[name] = float(value)
        elif value != unset:
            out[name] = value
    return out
