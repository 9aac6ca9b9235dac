"""Commands `stepmpc experiment push-comparison`, `stepmpc experiment push-sweep`,
`stepmpc experiment wavefield`, `stepmpc experiment faults` and `stepmpc report DIR...`."""

from __future__ import annotations

import argparse
import sys
from contextlib import contextmanager
from pathlib import Path

from stepmpc.commandline import check_seed


def _positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not value > 0:
        raise argparse.ArgumentTypeError(f"must be > 0 (got {text})")
    return value


def _float_list(text: str) -> tuple[float, ...]:
    return tuple(_positive_float(part) for part in text.split(","))


def _int_list(text: str) -> tuple[int, ...]:
    try:
        return tuple(int(part) for part in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a comma-separated list of integers") from None


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1 (got {text})")
    return value


def _directions(text: str) -> tuple[str, ...]:
    """Comma-separated push directions, names or degrees (experiments.pushes), each checked."""
    from .pushes import direction_angle

    parts = tuple(part.strip() for part in text.split(","))
    try:
        for part in parts:
            direction_angle(part)
    except ValueError as err:
        raise argparse.ArgumentTypeError(str(err)) from None
    return parts


def _choices_list(choices):
    def parse(text: str) -> tuple[str, ...]:
        values = tuple(text.split(","))
        bad = [v for v in values if v not in choices]
        if bad:
            raise argparse.ArgumentTypeError(f"unknown {', '.join(bad)} (choose from {', '.join(choices)})")
        return values
    return parse


def register(subparsers: argparse._SubParsersAction) -> None:
    from stepmpc.runtime.stepping import STRATEGIES

    from .jobs import AGF_CHOICES
    from .pushes import DIRECTIONS
    from .sweep import AFTER_PUSH_S, DEFAULT_IMPULSES, DEFAULT_PHASES, DEFAULT_SEEDS, GAITS

    experiment = subparsers.add_parser("experiment", help="the paper's experiments, reproducible (sessions on Dask)")
    group = experiment.add_subparsers(dest="experiment", metavar="EXPERIMENT", required=True)

    def common(parser, default_out: str, default_duration: float | None, push: bool = True,
               duration_default_text: str | None = None) -> None:
        parser.add_argument("--out", metavar="DIR", default=default_out, help=f"output directory (default {default_out})")
        parser.add_argument("--controllers", type=_choices_list(STRATEGIES), default=STRATEGIES, metavar="LIST",
                            help=f"comma-separated, from {', '.join(STRATEGIES)} (default: all)")
        parser.add_argument("--agf", choices=tuple(AGF_CHOICES), default="on",
                            help="adaptive gait frequency, eq. (15): on, off (K pinned to 1) or both (default on)")
        if push:
            parser.add_argument("--base", default="push", metavar="SCENARIO",
                                help="base scenario whose push is replaced (name or path; default push)")
        parser.add_argument("--sim-duration", type=_positive_float, default=default_duration, metavar="S",
                            help="simulated seconds per session (default: " + (duration_default_text or (
                                f"{default_duration:g}" if default_duration else "the scenario's")) + ")")
        _cluster_arguments(parser)
        parser.add_argument("--no-clips", action="store_true", help="skip the GIF clips")
        parser.add_argument("--quiet", action="store_true", help="no progress display")

    comparison = group.add_parser("push-comparison", help="Fig. 2: 28 N s forward push while standing, per controller")
    common(comparison, "experiments-out/push-comparison", None)
    comparison.add_argument("--seed", type=int, default=0, help="seed of the sessions (default 0)")
    comparison.add_argument("--no-escalation", action="store_true",
                            help="do not push survivors harder to find where they fall")
    comparison.set_defaults(func=run_comparison_command)

    sweep = group.add_parser("push-sweep", help="largest impulse survived per controller and direction")
    common(sweep, "experiments-out/push-sweep", None, duration_default_text=f"until {AFTER_PUSH_S:g} s after the push")
    sweep.add_argument("--impulses", type=_float_list, default=DEFAULT_IMPULSES, metavar="LIST",
                       help="N s, comma-separated (default " + ",".join(f"{j:g}" for j in DEFAULT_IMPULSES) + ")")
    sweep.add_argument("--directions", type=_directions, default=tuple(DIRECTIONS), metavar="LIST",
                       help=f"comma-separated names ({', '.join(DIRECTIONS)}) and/or angles in degrees from the "
                            "robot's heading, counter-clockwise (0 forward, 90 left, 180 backward, 270 or -90 right), "
                            "e.g. 0,45,90,135,180,225,270,315 (default: the four names); a list that starts with a "
                            "negative angle needs '=': --directions=-90,45")
    sweep.add_argument("--gait", choices=tuple(GAITS), default="stand",
                       help="pushed standing (--base), walking (--walk-base) or both (default stand)")
    sweep.add_argument("--phases", type=_positive_int, default=DEFAULT_PHASES, metavar="N",
                       help="walking: push times spread evenly over one nominal stride (two steps of "
                            f"gait.stance_duration) from the walking base's push (default {DEFAULT_PHASES})")
    sweep.add_argument("--walk-base", default="default", metavar="SCENARIO",
                       help="walking base scenario: its velocity command, and its push's start, link and point "
                            "(name or path; default default: 0.5 m/s from 1 s, pushed from 6 s)")
    sweep.add_argument("--seeds", type=_int_list, default=DEFAULT_SEEDS, metavar="LIST",
                       help="comma-separated (default " + ",".join(map(str, DEFAULT_SEEDS)) + ")")
    sweep.set_defaults(func=run_sweep_command)

    wavefield = group.add_parser("wavefield", help="Fig. 1 and 3: walk over the wave field, slope from proprioception")
    common(wavefield, "experiments-out/wavefield", None, push=False)
    wavefield.add_argument("--scenario", default="wavefield", metavar="NAME",
                           help="the terrain scenario (name or path; default wavefield)")
    wavefield.add_argument("--seed", type=int, default=0, help="seed of the sessions (default 0)")
    wavefield.set_defaults(func=run_wavefield_command)

    from .faults import FAULTS

    faults = group.add_parser("faults", help="the walk and the paper's push under each fault (and model mismatch) "
                                             "at graded levels")
    faults.add_argument("--out", metavar="DIR", default="experiments-out/faults",
                        help="output directory (default experiments-out/faults)")
    faults.add_argument("--faults", type=_choices_list(tuple(FAULTS)), default=tuple(FAULTS), metavar="LIST",
                        help=f"comma-separated, from {', '.join(FAULTS)} (default: all)")
    faults.add_argument("--levels", type=_positive_int, default=3, metavar="N",
                        help="each fault at its first N levels, mildest first (default 3: all)")
    faults.add_argument("--seeds", type=_int_list, default=(0,), metavar="LIST", help="comma-separated (default 0)")
    faults.add_argument("--controller", choices=STRATEGIES, default="lmpc", help="stepping strategy (default lmpc)")
    _cluster_arguments(faults)
    faults.add_argument("--quiet", action="store_true", help="no progress display")
    faults.set_defaults(func=run_faults_command)

    report = subparsers.add_parser("report", help="gather experiment directories into one Markdown report")
    report.add_argument("dirs", nargs="+", metavar="DIR", help="experiment output directories")
    report.add_argument("--out", metavar="FILE", default=None, help="report file (default: REPORT.md in the "
                        "first directory's parent)")
    report.set_defaults(func=run_report_command)


def _cluster_arguments(parser: argparse.ArgumentParser) -> None:
    """Where a campaign's sessions run (experiments/campaign.py)."""
    parser.add_argument("--processes", type=int, default=None, metavar="N",
                        help="sessions in parallel on the local Dask cluster (default: one per core)")
    parser.add_argument("--scheduler", default=None, metavar="ADDRESS",
                        help="run on the Dask cluster whose scheduler is at ADDRESS (e.g. tcp://HOST:8786) "
                             "instead of a local one; its workers need this code and config")


def _check_processes(args) -> None:
    if args.processes is not None and args.processes < 1:
        raise SystemExit("stepmpc experiment: --processes must be >= 1")
    if args.processes is not None and args.scheduler is not None:
        raise SystemExit("stepmpc experiment: --processes is for the local cluster; the scheduler's workers "
                         "are given by `dask worker`")


@contextmanager
def _campaign_errors(args):
    """A campaign that cannot run on its cluster ends the command with its one-line reason."""
    from .campaign import CampaignError

    try:
        yield
    except CampaignError as err:
        raise SystemExit(f"stepmpc experiment {args.experiment}: {err}") from None


def run_comparison_command(args) -> int:
    from .push_comparison import run_push_comparison

    _check_processes(args)
    check_seed(args.seed)
    with _campaign_errors(args):
        figures = run_push_comparison(args.out, args.controllers, args.agf, args.seed, args.base, args.sim_duration,
                                      escalate=not args.no_escalation, clips=not args.no_clips,
                                      processes=args.processes, config_dir=args.config,
                                      progress=None if args.quiet else sys.stderr, scheduler=args.scheduler)
    print((Path(args.out) / "table.md").read_text(), end="")
    return 0 if not any("error" in case for case in figures["cases"]) else 1


def run_sweep_command(args) -> int:
    from .sweep import SweepSettingsError, run_push_sweep

    _check_processes(args)
    try:
        with _campaign_errors(args):
            summary = run_push_sweep(args.out, args.controllers, args.impulses, args.directions, args.seeds,
                                     args.agf, args.base, args.sim_duration, args.processes, clips=not args.no_clips,
                                     config_dir=args.config, progress=None if args.quiet else sys.stderr,
                                     gait=args.gait, phases=args.phases, walk_base=args.walk_base,
                                     scheduler=args.scheduler)
    except SweepSettingsError as err:
        raise SystemExit(f"stepmpc experiment push-sweep: {err}") from None
    print((Path(args.out) / "table.md").read_text(), end="")
    return 0 if not summary["errors"] else 1


def run_wavefield_command(args) -> int:
    from .wavefield import run_wavefield

    _check_processes(args)
    check_seed(args.seed)
    with _campaign_errors(args):
        figures = run_wavefield(args.out, args.controllers, args.agf, args.seed, args.scenario, args.sim_duration,
                                clips=not args.no_clips, processes=args.processes, config_dir=args.config,
                                progress=None if args.quiet else sys.stderr, scheduler=args.scheduler)
    print((Path(args.out) / "table.md").read_text(), end="")
    return 0 if not any("error" in case for case in figures["cases"]) else 1


def run_faults_command(args) -> int:
    from .faults import run_faults

    _check_processes(args)
    with _campaign_errors(args):
        figures = run_faults(args.out, args.faults, args.levels, args.seeds, args.controller, args.processes,
                             args.config, progress=None if args.quiet else sys.stderr, scheduler=args.scheduler)
    print((Path(args.out) / "table.md").read_text(), end="")
    return 0 if not any(case["errors"] for case in figures["cases"]) else 1


def run_report_command(args) -> int:
    from .report import write_report

    path = write_report(args.dirs, args.out)
    print(path)
    return 0
