"""Build the coastline and border outlines the recorder draws offline.

    python tools/build_outlines.py COUNTRIES_110M_JSON

Input: ``countries-110m.json`` of the npm package ``world-atlas`` 2.0.2 (Natural Earth 4.1.0,
1:110m Admin 0 countries, public domain, as TopoJSON). Output:
``bellshadow_ros/viz/data/natural_earth_110m.npz``: every arc of the country outlines as a
[lat, lon] degree polyline (float32), split into coastlines (arcs one country uses: the
land's edge) and borders (arcs two countries share), with the offsets of each polyline.
"""

import json
import os
import sys

import numpy as np

OUT = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))),
                   "bellshadow_ros", "viz", "data", "natural_earth_110m.npz")


def decode_arcs(topo):
    """TopoJSON arcs (quantised, delta-encoded) as lists of [lon, lat] degree arrays."""
    sx, sy = topo["transform"]["scale"]
    tx, ty = topo["transform"]["translate"]
    out = []
    for arc in topo["arcs"]:
        q = np.cumsum(np.asarray(arc, float), axis=0)
        out.append(np.column_stack([q[:, 0] * sx + tx, q[:, 1] * sy + ty]))
    return out


def arc_uses(geometries):
    """How many geometries use each arc (an arc index ``~i`` is arc ``i`` reversed)."""
    uses = {}

    def walk(x, owner):
        if isinstance(x, int):
            uses.setdefault(x if x >= 0 else ~x, set()).add(owner)
        else:
            for y in x:
                walk(y, owner)
    for k, g in enumerate(geometries):
        walk(g.get("arcs", []), k)
    return {i: len(s) for i, s in uses.items()}


def drop_cuts(lines):
    """Split polylines where a segment runs along a cut Natural Earth makes, not a coast: the
    antimeridian (both ends at longitude +-180) or the South Pole's edge (latitude -90)."""
    out = []
    for ln in lines:
        on_cut = (np.abs(ln[:, 0]) > 179.999) | (ln[:, 1] < -89.99)
        cut = on_cut[1:] & on_cut[:-1]            # segment k: points k, k + 1
        start = 0
        for k in np.flatnonzero(cut):
            if k + 1 - start >= 2:
                out.append(ln[start:k + 1])
            start = k + 1
        if len(ln) - start >= 2:
            out.append(ln[start:])
    return out


def pack(lines):
    pts = np.concatenate([ln[:, ::-1] for ln in lines]).astype(np.float32)   # [lat, lon]
    offsets = np.cumsum([0] + [len(ln) for ln in lines]).astype(np.int64)
    return pts, offsets


def main():
    topo = json.load(open(sys.argv[1], encoding="utf-8"))
    arcs = decode_arcs(topo)
    uses = arc_uses(topo["objects"]["countries"]["geometries"])
    coast = drop_cuts([arcs[i] for i in sorted(uses) if uses[i] == 1])
    border = drop_cuts([arcs[i] for i in sorted(uses) if uses[i] >= 2])
    c_pts, c_off = pack(coast)
    b_pts, b_off = pack(border)
    np.savez_compressed(OUT, coast_lat_lon_deg=c_pts, coast_offsets=c_off,
                        border_lat_lon_deg=b_pts, border_offsets=b_off,
                        source=np.array("Natural Earth 4.1.0, 1:110m Admin 0 countries "
                                        "(public domain), via world-atlas 2.0.2"))
    print(f"wrote {OUT}: {len(coast)} coastline arcs ({len(c_pts)} points), {len(border)} "
          f"border arcs ({len(b_pts)} points)")


if __name__ == "__main__":
    main()
