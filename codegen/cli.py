"""Commands `stepmpc codegen [--check]` and `stepmpc build [--target ...]`."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from stepmpc.config import load_config


def register(subparsers: argparse._SubParsersAction) -> None:
    codegen = subparsers.add_parser("codegen", help="generate the LMPC's C code into generated/")
    codegen.add_argument("--check", action="store_true",
                         help="only check that generated/ matches the current inputs (non-zero exit if stale)")
    codegen.add_argument("--output", metavar="DIR", default=None, help="output directory (default generated/)")
    codegen.set_defaults(func=run_codegen)

    build = subparsers.add_parser("build", help="build the generated C with CMake")
    build.add_argument("--target", choices=("native", "aarch64"), default="native")
    build.set_defaults(func=run_build)


def run_codegen(args) -> int:
    from . import pipeline

    config = load_config(args.config)
    output = Path(args.output) if args.output else pipeline.GENERATED_DIR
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
    print(f"stepmpc build: {args.target} library and lmpc_test in {out}")
    return 0
