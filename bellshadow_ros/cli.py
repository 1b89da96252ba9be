"""The ``bellshadow`` command line.

  bellshadow launch CONFIG.yaml [--nodes a,b]   start the node graph (separate processes)
  bellshadow check CONFIG.yaml                  validate a configuration and summarise it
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

from .core.config import ConfigError, load_config


def _cmd_launch(args) -> int:
    from .launcher import RECORDER, launch, recordings_report
    cfg = load_config(args.config)
    nodes = args.nodes.split(",") if args.nodes else cfg["launch"]["nodes"]
    started = time.time()
    runs = []
    code = launch(args.config, nodes, restart=args.restart, runs=runs)
    if RECORDER in nodes and cfg["recorder"]["mode"] in ("auto", "save"):
        text, any_recording = recordings_report([r for r in runs if r.name == RECORDER],
                                                started)
        print(text, flush=True)
        if not any_recording:
            code = code or 1
    return code


def _cmd_check(args) -> int:
    from .core.graph.ephemeris import EphemerisModel
    try:
        cfg = load_config(args.config)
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
    return 0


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


def _cmd_config(args) -> int:
    from .core.config import defaults_yaml, json_schema_text
    sys.stdout.write(defaults_yaml() if args.defaults else json_schema_text())
    return 0


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="bellshadow", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("launch", help="start the node graph from a project YAML")
    p.add_argument("config")
    p.add_argument("--nodes", help="comma-separated node names (default: launch.nodes)")
    p.add_argument("--restart", choices=("on-failure", "never", "always"),
                   help="restart policy of every node (default: launch.restart and "
                        "launch.restart_overrides, on-failure)")
    p.set_defaults(func=_cmd_launch)
    p = sub.add_parser("check", help="validate a project YAML")
    p.add_argument("config")
    p.set_defaults(func=_cmd_check)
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
