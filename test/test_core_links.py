"""The link set the ephemeris node publishes: pairs, visibility and transmittance split."""

import numpy as np
import pytest

from bellshadow_ros.core.earth.orbits import Constellation, polar_ring, timescale
from bellshadow_ros.core.earth.stations import GroundStation, StationRegistry
from bellshadow_ros.core.graph.links import KIND_SPACE_GROUND, KIND_SPACE_SPACE, LinkModel
from bellshadow_ros.core.physics import channel


def test_every_pair_with_visibility_and_transmittance_split():
    ring = polar_ring(4, 500e3, "2026-06-21T00:00:00Z")
    state = Constellation(ring).at(timescale().utc(2026, 6, 21, 0, 3))
    lat, lon = np.degrees(state.latitude_rad[0]), np.degrees(state.longitude_rad[0])
    registry = StationRegistry([GroundStation("under", float(lat), float(lon)),
                                GroundStation("masked", float(lat) + 5.0, float(lon),
                                              elevation_mask_deg=89.0),
                                GroundStation("far", -float(lat), float(lon) + 180.0)])
    hw = channel.Hardware()
    links = LinkModel(hw, space_links=True, atmosphere_margin_m=100e3).compute(state, registry)
    ground = links.kind == KIND_SPACE_GROUND
    assert ground.sum() == 4 * 3 and (links.kind == KIND_SPACE_SPACE).sum() == 6
    assert links.link_ids[:3] == ["ring_00__under", "ring_00__masked", "ring_00__far"]
    by_id = dict(zip(links.link_ids, range(len(links))))
    k = by_id["ring_00__under"]
    assert links.visible[k] and links.range_m[k] == pytest.approx(state.altitude_m[0], abs=1.0)
    assert np.degrees(links.elevation_rad[k]) == pytest.approx(90.0, abs=0.01)
    # Overhead: eta_fs at 500 km, eta_atm = eta_zenith, eta_det = detector_efficiency.
    assert links.eta_diffraction[k] == pytest.approx(
        channel.eta_fs(links.range_m[k], hw.sat_telescope_radius_m, 0.60, hw.wavelength_m))
    assert links.eta_atmosphere[k] == pytest.approx(hw.eta_zenith, rel=1e-6)
    assert links.eta_total[k] == pytest.approx(
        links.eta_diffraction[k] * links.eta_atmosphere[k] * 0.5)
    assert not links.visible[by_id["ring_00__masked"]]      # below its 89 deg mask
    assert not links.visible[by_id["ring_00__far"]]         # other side of the Earth
    assert links.eta_atmosphere[by_id["ring_00__far"]] == 0.0
    # Space links in a 4-ring at 500 km: neighbours (90 deg apart) are hidden by the Earth.
    space = ~ground
    assert not links.visible[space].any()
    two = LinkModel(hw, space_links=True).compute(
        Constellation(polar_ring(12, 500e3, "2026-06-21T00:00:00Z")).at(
            timescale().utc(2026, 6, 21)), StationRegistry())
    # 12-ring: 30 deg neighbours see each other (chord 163+ km up), 60 deg ones do not.
    assert two.visible.sum() == 12
    assert (two.eta_atmosphere == 1.0).all()
    assert (two.eta_detector == hw.sat_detector_efficiency).all()
