"""The bellshadow command line.

  bellshadow launch CONFIG.yaml [--nodes a,b]   start the node graph (separate processes)
  bellshadow check CONFIG.yaml                  validate a configuration, summarise it, and
                                                list the run's passes over each station
  bellshadow params CONFIG.yaml [-o FILE]       the nodes' parameters as a --params-file YAML
  bellshadow replay BAG CONFIG.yaml             feed a recorded bag back through bell_test,
                                                shadow and the recorder
  bellshadow reproduce FIGURE|all [--quick]     the paper's result figures: PNG, JSON, .rrd
  bellshadow reproduce --list | --report        their names; REPRODUCTION.md from the JSONs
  bellshadow bench NAME                         run a benchmark from bench/ (ephemeris, core, ...)
  bellshadow config --defaults                  print every key with its default, as commented YAML
  bellshadow config --json-schema               print the JSON Schema of a configuration file
"""

from __future__ import annotations

import argparse
import os
import runpy
import sys
import time

from .core.config import ConfigError, check_recording, load_config


def _cmd_launch(args) -> int:
    from .launcher import RECORDER, launch
    from .viz.recordings import recordings_report
    cfg = load_config(args.config)
    nodes = args.nodes.split(",") if args.nodes else cfg["launch"]["nodes"]
    if RECORDER in nodes:
        check_recording(cfg)     # refused before any node starts (exit code 2)
    started = time.time()
    runs = []
    code = launch(args.config, nodes, restart=args.restart, runs=runs,
                  namespace=args.namespace, shard=args.shard)
    recorder_runs = [r for r in runs if r.name == RECORDER]
    if RECORDER in nodes:
        _print_summary(recorder_runs, cfg, started, args.summary_json)
    saves_rrd = cfg["recorder"]["mode"] in ("auto", "save")
    if RECORDER in nodes and (saves_rrd or cfg["recorder"]["bag_path"]):
        # no recording, or one not finalised (.rrd without footer, bag not closed): code 1
        text, finished = recordings_report(recorder_runs, started, rrd=saves_rrd)
        print(text, flush=True)
        if not finished:
            code = code or 1
    return code


def _print_summary(recorder_runs, cfg, started: float, json_path: str | None) -> None:
    """The run summary each recorder run wrote (``core/graph/summary.py``): printed as tables,
    and with ``--summary-json`` written as one JSON (every run's, and the files)."""
    import json

    from .core.graph.summary import format_summary, summary_path
    found = []
    for r in recorder_runs:
        path = summary_path(r.recording or cfg["recorder"]["rrd_path"])
        if os.path.exists(path) and os.path.getmtime(path) >= started:
            with open(path, encoding="utf-8") as f:
                found.append((path, json.load(f)))
    if not found:
        print("\nNo run summary: the recorder wrote none (see its lines above)", flush=True)
        return
    for path, d in found:
        print(f"\nRun summary ({path}):\n{format_summary(d)}", flush=True)
    if json_path:
        files = {"recordings": [r.recording for r in recorder_runs if r.recording],
                 "bag": cfg["recorder"]["bag_path"]}
        out = dict(found[-1][1], files=files, runs=[d for _, d in found])
        with open(json_path, "w", encoding="utf-8") as f:
            json.dump(out, f, indent=1)
        print(f"summary: {json_path}", flush=True)


def _cmd_check(args) -> int:
    from .core.graph.ephemeris import EphemerisModel
    try:
        cfg = load_config(args.config)
        check_recording(cfg)
        model = EphemerisModel.from_config(cfg)
    except ValueError as e:  # ConfigError, and the model's own (OrbitError, StationError...)
        text = str(e).replace("\r", " ").replace("\n", " ")
        print(f"bellshadow: {text}", file=sys.stderr)   # one line, exit code 2
        return 2
    print(f"{cfg['_path']}: ok")
    print(f"  satellites: {len(model.constellation)} ({', '.join(model.constellation.ids[:8])}"
          f"{', ...' if len(model.constellation) > 8 else ''})")
    print(f"  stations:   {len(model.registry)} ({', '.join(model.registry.ids[:8])})")
    print(f"  sim start:  {model.start_utc}, time scale {cfg['time']['time_scale']:g}, "
          f"duration {cfg['time']['duration_s']:g} s")
    _print_passes(cfg, model)
    return 0


#: Passes listed by ``bellshadow check`` for a run without an end: its first day.
CHECK_UNBOUNDED_S = 86400.0
#: At most this many satellites x stations are searched for passes (find_events per pair).
CHECK_MAX_PAIRS = 400


def _print_passes(cfg, model) -> None:
    """Each station's passes in the run (Skyfield's find_events: rise, culmination with its
    elevation, set) and each double downlink's common windows."""
    from .core.earth.passes import common_windows, station_passes
    from .core.graph.plan import parse_pairs
    span = cfg["time"]["duration_s"] or CHECK_UNBOUNDED_S
    sats, stations = model.constellation.satellites, list(model.registry)
    what = "the run" if cfg["time"]["duration_s"] else "the first day (the run has no end)"
    if len(sats) * len(stations) > CHECK_MAX_PAIRS:
        print(f"  passes:     not listed ({len(sats)} satellites x {len(stations)} stations; "
              f"at most {CHECK_MAX_PAIRS} pairs)")
        return
    print(f"  passes in {what} ({span:g} s), above each station's elevation mask:")
    by_station = {}
    for st in stations:
        ps = by_station[st.id] = station_passes(sats, st, model.start_utc, span)
        if not ps:
            print(f"    {st.id}: none")
        for p in ps:
            rise = p.rise_utc if p.rising else f"{p.rise_utc} (under way at the start)"
            end = p.set_utc if p.setting else f"{p.set_utc} (still up at the end)"
            print(f"    {st.id}: {p.satellite_id} rises {rise}, culminates {p.culmination_utc} "
                  f"at {p.max_elevation_deg:.1f} deg, sets {end} ({p.duration_s:.0f} s)")
    pairs = parse_pairs(cfg["link_emulator"]["double_downlink_pairs"],
                        "link_emulator.double_downlink_pairs")
    if pairs:
        print("  double downlinks, common windows (one satellite above both masks):")
    for a, b in pairs:
        if a not in by_station or b not in by_station:
            print(f"    {a}:{b}: a station registers at run time; not known here")
            continue
        ws = common_windows(by_station[a], by_station[b])
        if not ws:
            print(f"    {a}:{b}: none")
        for sat_id, lo, hi in ws:
            print(f"    {a}:{b}: {sat_id} {lo} to {hi}")


def _cmd_params(args) -> int:
    from .core.config.params import params_file
    from .launcher import check_namespace
    cfg = load_config(args.config)
    nodes = args.nodes.split(",") if args.nodes else None
    for n in nodes or ():
        if n not in cfg["launch"]["nodes"] and n not in _node_names():
            raise ValueError(f"--nodes: unknown node {n!r} (known: {', '.join(_node_names())})")
    text = params_file(cfg, nodes, check_namespace(args.namespace))
    if args.output:
        with open(args.output, "w", encoding="utf-8") as f:
            f.write(text)
        print(f"wrote {args.output}")
    else:
        sys.stdout.write(text)
    return 0


def _cmd_replay(args) -> int:
    from .replay import REPLAY_NODES, replay
    nodes = args.nodes.split(",") if args.nodes else list(REPLAY_NODES)
    for n in nodes:
        if n not in REPLAY_NODES:
            raise ValueError(f"--nodes: {n!r} is not replayed to (known: "
                             f"{', '.join(REPLAY_NODES)})")
    return replay(args.bag, args.config, nodes, args.time_scale)


def _node_names():
    from .core.config import NODE_NAMES
    return NODE_NAMES


def _cmd_bench(args) -> int:
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    path = os.path.join(root, "bench", f"bench_{args.name}.py")
    if not os.path.exists(path):
        names = sorted(f[6:-3] for f in os.listdir(os.path.join(root, "bench"))
                       if f.startswith("bench_") and f.endswith(".py"))
        print(f"no benchmark {args.name!r}; known: {', '.join(names)}", file=sys.stderr)
        return 2
    sys.argv = [path] + args.rest
    runpy.run_path(path, run_name="__main__")
    return 0


def _cmd_reproduce(args) -> int:
    from . import repro
    from .repro.report import write_report
    if args.list:
        for name, modname in repro.FIGURES.items():
            mod = repro.figure_module(name)
            label = mod.PAPER_LABEL or "beyond the paper"
            print(f"{name:28s} {mod.TITLE} ({label})")
        return 0
    if args.report:
        path, missing = write_report(args.out, args.report_path)
        print(f"wrote {path}" + (f" (not generated: {', '.join(missing)})" if missing else ""))
        return 0
    if not args.figure:
        raise ValueError("reproduce: name a figure (or all); --list gives the names")
    if args.jobs < 1:
        raise ValueError(f"reproduce: --jobs {args.jobs}: need at least 1")
    names = list(repro.FIGURES) if args.figure == "all" else args.figure.split(",")
    for n in names:
        repro.figure_module(n)   # unknown names fail before any work
    ctx = repro.Context(out_dir=args.out, quick=args.quick, seed=args.seed,
                        progress=not args.no_progress, workers=args.workers)
    failed = 0
    for n, fig in zip(names, repro.run_many(names, ctx, args.jobs)):
        st = fig.statements
        bad = sum(s.agrees is False for s in st)
        print(f"\n{n}{' (quick)' if args.quick else ''}: {fig.title}, "
              f"{fig.params['wall_s']:.1f} s; files: "
              f"{', '.join(os.path.join(args.out, f) for f in fig.files)}")
        for s in st:
            mark = {True: "agrees", False: "DIFFERS", None: "reported"}[s.agrees]
            print(f"  [{mark}] paper: {s.claim}\n            ours: {s.ours}"
                  + (f"\n            why: {s.why}" if s.why and s.agrees is not True else ""))
        failed += bad
    return 0


def _cmd_config(args) -> int:
    from .core.config import defaults_yaml, json_schema_text
    sys.stdout.write(defaults_yaml() if args.defaults else json_schema_text())
    return 0


def main(argv=None) -> int:
    from . import __version__
    parser = argparse.ArgumentParser(prog="bellshadow", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--version", action="version", version=f"bellshadow {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("launch", help="start the node graph from a project YAML")
    p.add_argument("config")
    p.add_argument("--nodes", help="comma-separated node names (default: launch.nodes)")
    p.add_argument("--restart", choices=("on-failure", "never", "always"),
                   help="restart policy of every node (default: launch.restart and "
                        "launch.restart_overrides, on-failure)")
    p.add_argument("--namespace", default="/",
                   help="ROS namespace of the nodes, their topics, services and sim clock "
                        "(two graphs in two namespaces share a domain; default: /)")
    p.add_argument("--shard", metavar="K/N",
                   help="this host's share: link_emulator, coincidence, bell_test and shadow "
                        "own shard K of N of the satellites (default: the config's shard, 1/1)")
    p.add_argument("--summary-json", metavar="PATH",
                   help="also write the end-of-run summary (per link and per shadow "
                        "scenario, and the files written) to this JSON file")
    p.set_defaults(func=_cmd_launch)
    p = sub.add_parser("check", help="validate a project YAML; list its passes")
    p.add_argument("config")
    p.set_defaults(func=_cmd_check)
    p = sub.add_parser("params", help="the nodes' ROS 2 parameters of a project YAML, as a "
                                      "--params-file YAML")
    p.add_argument("config")
    p.add_argument("--nodes", help="comma-separated node names (default: launch.nodes)")
    p.add_argument("--namespace", default="/", help="the graph's namespace (default: /)")
    p.add_argument("-o", "--output", help="write it to this file (default: standard output)")
    p.set_defaults(func=_cmd_params)
    p = sub.add_parser("replay", help="feed a recorded rosbag2 bag (recorder.bag_path) back "
                                      "through bell_test, shadow and the recorder")
    p.add_argument("bag")
    p.add_argument("config", help="the project YAML of the nodes (its recorder.bag_path, if "
                                  "set, records the replay)")
    p.add_argument("--nodes", help="comma-separated, of bell_test, shadow, rerun_recorder "
                                   "(default: all three)")
    p.add_argument("--time-scale", type=float, help="sim seconds per wall second (default: "
                                                    "time.time_scale)")
    p.set_defaults(func=_cmd_replay)
    p = sub.add_parser("reproduce", help="the paper's result figures (PNG, JSON, .rrd) and "
                                         "what differs; --list names them")
    p.add_argument("figure", nargs="?", help="a figure's name, several joined by commas, or all")
    p.add_argument("--quick", action="store_true",
                   help="the small variants (coarse grids, short spans; seconds each)")
    p.add_argument("--out", default="out/reproduce", help="directory of the files "
                                                          "(default: out/reproduce)")
    p.add_argument("--list", action="store_true", help="list the figures and stop")
    p.add_argument("--report", action="store_true",
                   help="write the report (--report-path) from the JSONs in --out and stop")
    p.add_argument("--report-path", default="REPRODUCTION.md",
                   help="where --report writes (default: REPRODUCTION.md)")
    p.add_argument("--seed", type=int, default=20260621, help="root seed (default: 20260621)")
    p.add_argument("--workers", type=int, default=1,
                   help="worker processes for the shadows (default: 1)")
    p.add_argument("--jobs", type=int, default=1,
                   help="figures made at once, each in a worker process (default: 1)")
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    p.set_defaults(func=_cmd_reproduce)
    p = sub.add_parser("bench", help="run a benchmark script from bench/")
    p.add_argument("name")
    p.add_argument("rest", nargs=argparse.REMAINDER)
    p.set_defaults(func=_cmd_bench)
    p = sub.add_parser("config", help="print the configuration schema")
    what = p.add_mutually_exclusive_group(required=True)
    what.add_argument("--defaults", action="store_true",
                      help="every key with its default, description, unit and range (YAML)")
    what.add_argument("--json-schema", action="store_true",
                      help="JSON Schema of a configuration file (for editors)")
    p.set_defaults(func=_cmd_config)
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except (ConfigError, ValueError) as e:
        print(f"bellshadow: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    raise SystemExit(main())
