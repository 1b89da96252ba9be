"""The result of a shadow computation: per-cell statistics and verdicts, and its figures."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..earth.geometry import ecef_to_geodetic
from ..earth.grid import Grid
from ..physics.scenarios import CONSTELLATION
from .params import ShadowParams


@dataclass
class Shadow:
    """One shadow at one instant; per-cell arrays are over ``cells`` (the visible cells).

    ``s_mean``, ``s_sigma`` (NaN where undefined), ``n_undefined`` runs without S, ``qber``
    (pooled, NaN where no key-basis coincidence or no key settings), ``coincidences_per_run``,
    ``passed`` the scenario's verdict (the Bell test, or QBER / precision), ``t_bin_s`` for the
    QCS scenarios, ``sampled`` False where the cell was not sampled because it provably could
    not pass (``ShadowParams.skip_below_probability``).  ``reference``: (id, latitude_deg,
    longitude_deg) or None.  ``pass_probability``: each cell's probability of passing, 0..1,
    from the tabulated engine (``passed`` is then a draw of it; 0 or 1, the verdict, from the
    asymptotic one; None from the Monte Carlo and for a constellation shadow).
    """

    scenario: str
    satellite_ids: list
    unix_ns: int
    grid: Grid
    cells: np.ndarray
    s_mean: np.ndarray
    s_sigma: np.ndarray
    n_undefined: np.ndarray
    qber: np.ndarray
    coincidences_per_run: np.ndarray
    passed: np.ndarray
    params: ShadowParams
    subsatellite_deg: tuple
    reference: tuple | None = None
    t_bin_s: np.ndarray | None = None
    sampled: np.ndarray | None = None
    pass_probability: np.ndarray | None = None
    extra: dict = field(default_factory=dict)

    @property
    def latitude_deg(self):
        return self.grid.latitude_deg[self.cells]

    @property
    def longitude_deg(self):
        return self.grid.longitude_deg[self.cells]

    @property
    def cell_area_m2(self):
        return self.grid.area_m2[self.cells]

    @property
    def visibility_area_m2(self) -> float:
        return float(self.cell_area_m2.sum())

    @property
    def shadow_area_m2(self) -> float:
        return float(self.cell_area_m2[self.passed].sum())

    @property
    def fraction(self) -> float:
        """Shadow area / visibility-shadow area (NaN when nothing is visible)."""
        v = self.visibility_area_m2
        return self.shadow_area_m2 / v if v > 0 else float("nan")

    @property
    def expected_shadow_area_m2(self) -> float:
        """Expected Bell-shadow area, m^2: the sum of cell area times pass probability (NaN
        without ``pass_probability``)."""
        if self.pass_probability is None:
            return float("nan")
        return float(self.cell_area_m2 @ self.pass_probability)

    @property
    def expected_shadow_area_sd_m2(self) -> float:
        """Standard deviation of the shadow area, m^2, cells drawn independently:
        ``sqrt(sum a^2 P (1 - P))`` (NaN without ``pass_probability``)."""
        if self.pass_probability is None:
            return float("nan")
        q = self.pass_probability
        return float(np.sqrt((self.cell_area_m2 ** 2) @ (q * (1.0 - q))))

    @property
    def expected_fraction(self) -> float:
        """Expected shadow area / visibility-shadow area (NaN when nothing is visible or
        without ``pass_probability``)."""
        v = self.visibility_area_m2
        return self.expected_shadow_area_m2 / v if v > 0 else float("nan")

    def centroid_deg(self) -> tuple:
        """Area-weighted centroid (latitude_deg, longitude_deg) of the shadow (NaN if empty)."""
        c = self.cells[self.passed]
        if c.size == 0:
            return (float("nan"), float("nan"))
        m = (self.grid.unit[c] * self.grid.area_m2[c, None]).sum(axis=0)
        lat, lon, _ = ecef_to_geodetic(m / np.linalg.norm(m) * 6371e3)
        return (float(np.degrees(lat)), float(np.degrees(lon)))

    @property
    def edge_density(self) -> float:
        """Passing area fraction of the visible cells in the shadow's outer annulus (module doc);
        NaN for a constellation shadow (several patches: see each of
        ``extra['satellite_shadows']``)."""
        c = self.cells[self.passed]
        if c.size == 0 or self.scenario == CONSTELLATION:
            return float("nan")
        m = (self.grid.unit[c] * self.grid.area_m2[c, None]).sum(axis=0)
        m /= np.linalg.norm(m)
        ang = np.arccos(np.clip(self.grid.unit[self.cells] @ m, -1.0, 1.0))
        r_max = ang[self.passed].max()
        band = (ang >= 0.8 * r_max) & (ang <= r_max)
        a = self.cell_area_m2
        tot = a[band].sum()
        return float(a[band & self.passed].sum() / tot) if tot > 0 else float("nan")

    def summary(self) -> dict:
        return {"scenario": self.scenario, "satellites": list(self.satellite_ids),
                "shadow_area_km2": self.shadow_area_m2 / 1e6,
                "visibility_area_km2": self.visibility_area_m2 / 1e6,
                "fraction": self.fraction, "edge_density": self.edge_density,
                "expected_shadow_area_km2": self.expected_shadow_area_m2 / 1e6,
                "expected_shadow_area_sd_km2": self.expected_shadow_area_sd_m2 / 1e6}

