"""Commands `stepmpc codegen [--check]` and `stepmpc build [--target ...]`."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from stepmpc import paths
from stepmpc.config import load_config


def register(subparsers: argparse._SubParsersAction) -> None:
    codegen = subparsers.add_parser("codegen",
                                    help="generate the LMPC's and the TSC's C code (into generated/ in a checkout)")
    codegen.add_argument("--check", action="store_true",
                         help="only check that the generated tree in use matches the current inputs "
                              "(non-zero exit if stale)")
    codegen.add_argument("--output", metavar="DIR", default=None,
                         help="output directory (default: generated/ in a checkout; for an installed package "
                              "$XDG_DATA_HOME/stepmpc/generated, which builds and sessions then use)")
    codegen.set_defaults(func=run_codegen)

    build = subparsers.add_parser("build", help="build the generated C with CMake (into build/ in a checkout; "
                                                "for an installed package $XDG_CACHE_HOME/stepmpc/build)")
    build.add_argument("--target", choices=("native", "aarch64"), default="native")
    build.set_defaults(func=run_build)


def run_codegen(args) -> int:
    from . import pipeline

    config = load_config(args.config)
    if args.output:
        output = Path(args.output)
    else:  # check the tree builds and sessions use; write where the user may (never site-packages)
        output = paths.generated_dir() if args.check else paths.codegen_output_dir()
    if args.check:
        try:
            digest = pipeline.check(config, output)
        except pipeline.StaleError as err:
            print(f"stepmpc codegen --check: {err}", file=sys.stderr)
            return 1
        print(f"stepmpc codegen --check: {output} is up to date (input hash {digest[:12]})")
        return 0
    print(pipeline.generate(config, output).text())
    return 0


def run_build(args) -> int:
    from .build import BuildError, build

    try:
        out = build(args.target)
    except BuildError as err:
        print(f"stepmpc build: {err}", file=sys.stderr)
        return 1
    print(f"stepmpc build: {args.target} LMPC and TSC libraries, lmpc_test, tsc_test and solvers_test in {out}")
    return 0
