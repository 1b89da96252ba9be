"""Rerun visualisation of the bellshadow graph (no rclpy: plain numbers, arrays, core objects).

One log function per concern, each taking a ``rerun.RecordingStream`` and plain values, and the
viewer layout in code (:func:`blueprint.default_blueprint`). :class:`recorder.SceneRecorder`
holds the little state that spans messages (orbit tracks, link verdicts, station positions) and
is what the ``rerun_recorder`` node and ``bench/bench_recorder.py`` drive.

Entity paths (3D in ECEF kilometres under ``/world``, the 2D map under ``/map``, plots under
``/plots``):

  /world/earth/{globe,graticule,cities}      static
  /world/satellites                          Points3D, one instance per satellite, labelled
  /world/orbits                              LineStrips3D, one strip per satellite (past track)
  /world/stations                            Points3D, labelled
  /world/links                               LineStrips3D, visible links, coloured by verdict
  /world/shadows/<scenario>/<sat>/cells      Points3D, one per listed cell, coloured by S
  /world/shadows/<scenario>/<sat>/visibility_outline  LineStrips3D
                                             (<sat>: the satellite id, or "constellation")
  /map/{cities,stations,satellites,ground_tracks}  GeoPoints / GeoLineStrings
  /map/earth/{coastlines,borders}            static, the world (off the default map)
  /map/region/{coastlines,borders}           static, around the stations (the default map)
  /map/shadows/<scenario>/<sat>/{cells,visibility_outline}
  /plots/s/<link_id>/{mean,lower,upper}, /plots/s/local_bound (S = 2)
  /plots/qber/<link_id>, /plots/qber/security_limit (0.11)
  /plots/rate/<link_id>                      coincidence rate, hertz
  /plots/shadow_area/<scenario>/<sat>/{visibility,shadow}   square kilometres
"""

from .recorder import TIMELINE, SceneRecorder

__all__ = ["SceneRecorder", "TIMELINE"]
