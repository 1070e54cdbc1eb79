"""The ``dcoc`` command: ``dcoc studies`` lists the case studies, ``dcoc run STUDY [--quick] [--out DIR]``
reproduces one and writes DIR/results.json and PNG figures, ``dcoc plot DIR`` redraws the figures of a run from its
results.json without recomputing anything, ``dcoc compare A B`` compares the metrics of two runs key by key,
``dcoc report DIR`` writes one HTML page of every run under DIR, ``dcoc calibrate-traffic`` counts the driving
model's events in SUMO traffic (Section 4.5.4), and ``dcoc run all [--quick] [--out DIR]`` runs
every study into DIR/STUDY and writes that page."""

from __future__ import annotations

import argparse
import sys


def _calibrate_traffic(args) -> int:
    """Write the counts of a SUMO calibration atomically (a temporary file renamed into place)."""
    import os
    from pathlib import Path

    from .traffic import calibrate_from_sumo

    try:
        if args.acc_lead:
            from .traffic import calibrate_lead_speed

            text = calibrate_lead_speed(args.steps, args.seed, episode_steps=args.episode_steps, progress=True)
            summary = "lead-speed transition counts"
        else:
            cal = calibrate_from_sumo(args.steps, args.seed, episode_steps=args.episode_steps, progress=True)
            text, summary = cal.to_json(), cal.coverage()
    except (ValueError, ImportError) as exc:
        print(f"dcoc: {exc}", file=sys.stderr)
        return 2
    out = Path(args.out or ("acc_lead_speed_sumo.json" if args.acc_lead else "driving_calibration.json"))
    tmp = out.with_name(out.name + ".tmp")
    tmp.write_text(text)
    os.replace(tmp, out)
    print(f"wrote {out}: {summary}")
    return 0


def main(argv=None) -> int:
    from ._version import __version__

    parser = argparse.ArgumentParser(prog="dcoc", description="Drift counteraction optimal control")
    parser.add_argument("--version", action="version", version=f"dcoc {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)
    sub.add_parser("studies", help="list the case studies")
    run = sub.add_parser("run", help="run a case study")
    run.add_argument("study", help="study id (see 'dcoc studies'), or 'all'")
    run.add_argument("--quick", action="store_true", help="smaller grids / fewer runs, finishes in seconds")
    run.add_argument("--out", default=None, help="output folder (default results/STUDY, results/STUDY-quick)")
    run.add_argument("--no-progress", action="store_true", help="no progress bars")
    run.add_argument("--format", default="png", choices=("png", "svg", "pdf"), help="figure file format (png)")
    run.add_argument("--scheduler", default=None, metavar="ADDRESS",
                     help="run on a Dask cluster: a scheduler's address, or 'local' for a LocalCluster here "
                          "(needs the extra dcoc[cluster]; the results are those of a local run)")
    run.add_argument("--workers", type=int, default=2, help="workers of --scheduler local (2)")
    run.add_argument("--checkpoint", action="store_true",
                     help="the long solves write checkpoints into OUT/checkpoints (removed when the run completes)")
    run.add_argument("--resume", action="store_true",
                     help="continue an interrupted --checkpoint run from OUT/checkpoints (same --out and --set)")
    run.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                     help="replace one of the mode's settings (VALUE in JSON, e.g. runs=100 or grids=[2,3]; "
                          "repeatable); the run goes to results/STUDY-set unless --out is given")
    plot = sub.add_parser("plot", help="redraw the figures of a run from its results.json")
    plot.add_argument("dir", help="the output folder of a run (holding results.json)")
    plot.add_argument("--format", default="png", choices=("png", "svg", "pdf"), help="figure file format (png)")
    cmp_ = sub.add_parser("compare", help="compare the metrics of two runs (or two folders of runs) key by key")
    cmp_.add_argument("a")
    cmp_.add_argument("b")
    cmp_.add_argument("--ignore", default=None, help="regular expression of keys to count apart (default: timings)")
    rep = sub.add_parser("report", help="one HTML page of every results.json under a folder")
    rep.add_argument("dir")
    rep.add_argument("--out", default=None, help="the page (default DIR/report.html)")
    cal = sub.add_parser("calibrate-traffic", help="calibrate the driving model (Section 4.5.4) from SUMO traffic")
    cal.add_argument("--seed", type=int, default=0)
    cal.add_argument("--steps", type=int, default=200_000)
    cal.add_argument("--episode-steps", type=int, default=2000)
    cal.add_argument("--out", default=None, help="the JSON file to write (default driving_calibration.json, with "
                     "--acc-lead acc_lead_speed_sumo.json)")
    cal.add_argument("--acc-lead", action="store_true",
                     help="count the ACC lead-speed chain (Sections 4.6.3, 5.5.2) instead of the driving model")
    args = parser.parse_args(argv)

    if args.command == "calibrate-traffic":
        return _calibrate_traffic(args)

    from .studies import REGISTRY, run_study
    from .studies._base import TIMING_KEYS, compare_runs, redraw

    if args.command == "compare":
        try:
            result = compare_runs(args.a, args.b, args.ignore or TIMING_KEYS)
        except (FileNotFoundError, KeyError, ValueError) as exc:
            print(f"dcoc: {exc}", file=sys.stderr)
            return 2
        for sid, r in result.items():
            print(f"{sid}: {r['keys']} keys, {len(r['differ'])} differ, {r['ignored']} timing keys differ")
            for k, x, y in r["differ"]:
                print(f"   {k}: {str(x)[:70]} -> {str(y)[:70]}")
        return 1 if any(r["differ"] for r in result.values()) else 0

    if args.command == "report":
        from .studies.report import write_report

        try:
            print(f"wrote {write_report(args.dir, args.out)}")
        except (FileNotFoundError, ValueError) as exc:
            print(f"dcoc: {exc}", file=sys.stderr)
            return 2
        return 0

    if args.command == "plot":
        try:
            redraw(args.dir, fmt=args.format)
        except (FileNotFoundError, ValueError, KeyError) as exc:
            print(f"dcoc: {exc}", file=sys.stderr)
            return 2
        return 0

    if args.command == "studies":
        width = max(len(s) for s in REGISTRY)
        for sid, st in REGISTRY.items():
            parts = f" [parts: {', '.join(st.parts)}]" if st.parts else ""
            print(f"{sid:<{width}}  Section {st.section:<8}  {st.title}{parts}")
        return 0
    if args.scheduler is None:
        return _run_command(args, REGISTRY, run_study)
    import contextlib

    from .parallel import use_cluster

    with contextlib.ExitStack() as stack:
        try:
            stack.enter_context(use_cluster(args.scheduler, workers=args.workers))
        except (ImportError, ValueError, OSError, TimeoutError) as exc:
            print(f"dcoc: --scheduler {args.scheduler}: {exc}", file=sys.stderr)
            return 2
        return _run_command(args, REGISTRY, run_study)


def _run_command(args, REGISTRY, run_study) -> int:
    """``dcoc run STUDY|all`` (on the cluster of ``--scheduler`` when given)."""
    if args.study == "all":
        from pathlib import Path

        if args.set:
            print("dcoc: --set applies to one study, not to 'all'", file=sys.stderr)
            return 2

        from .studies.report import write_report

        root = Path(args.out or ("results/all-quick" if args.quick else "results/all"))
        try:
            for sid, study in REGISTRY.items():
                why = study.missing()
                if why:
                    print(f"dcoc: skipped {sid}: {why}", file=sys.stderr)
                    continue
                run_study(sid, quick=args.quick, out=root / sid, progress=not args.no_progress,
                          figure_format=args.format, checkpoints=args.checkpoint, resume=args.resume)
        except KeyboardInterrupt:
            print("dcoc: interrupted; the studies finished so far keep their results files", file=sys.stderr)
            return 130
        print(f"wrote {write_report(root)}")
        return 0
    if args.study not in REGISTRY:
        print(f"dcoc: unknown study {args.study!r}; known: {', '.join(REGISTRY)}", file=sys.stderr)
        return 2
    why = REGISTRY[args.study].missing()
    if why:
        print(f"dcoc: {why}", file=sys.stderr)
        return 2
    try:
        overrides = _overrides(args.set)
        REGISTRY[args.study].config(args.quick, overrides)  # a bad setting is refused before any work
    except ValueError as exc:
        print(f"dcoc: {exc}", file=sys.stderr)
        return 2
    from .io import SolutionFileError

    try:
        run_study(args.study, quick=args.quick, out=args.out, progress=not args.no_progress, overrides=overrides,
                  figure_format=args.format, checkpoints=args.checkpoint, resume=args.resume)
    except KeyboardInterrupt:
        again = (" (the solves' checkpoints are kept: the same command with --resume continues)"
                 if args.checkpoint or args.resume else "")
        print(f"dcoc: interrupted; no results file was written{again}", file=sys.stderr)
        return 130
    except (NotADirectoryError, SolutionFileError) as exc:  # a bad --out, a checkpoint that cannot be resumed
        print(f"dcoc: {exc}", file=sys.stderr)
        return 2
    return 0


def _overrides(items) -> dict:
    """``KEY=VALUE`` pairs of ``--set``, each VALUE read as JSON (a bare word stays a string)."""
    import json

    out = {}
    for item in items:
        key, sep, text = item.partition("=")
        if not sep or not key.strip():
            raise ValueError(f"--set expects KEY=VALUE, got {item!r}")
        try:
            out[key.strip()] = json.loads(text)
        except json.JSONDecodeError:
            out[key.strip()] = text
    return out


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
