"""Commands `stepmpc codegen [--check]`, `stepmpc build [--target ...]`, `stepmpc bench lmpc`."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from stepmpc.cli import bench_subparsers, print_json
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

    lmpc = bench_subparsers(subparsers).add_parser("lmpc", help="time the generated LMPC against references")
    lmpc.add_argument("--json", action="store_true", help="print one JSON object (the only output form)")
    lmpc.add_argument("--problems", type=int, default=1000, help="problems in the sequence (>= 1000)")
    lmpc.set_defaults(func=run_bench)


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


def run_bench(args) -> int:
    from .bench import run

    if args.problems < 1000:
        print("stepmpc bench lmpc: --problems must be >= 1000", file=sys.stderr)
        return 2
    print_json(run(load_config(args.config), args.problems))
    return 0
