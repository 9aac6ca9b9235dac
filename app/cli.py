"""The `stepmpc` command.

Each package contributes its subcommands through a `register(subparsers)` function in its own
`cli` module, listed in COMMAND_MODULES; this module only dispatches. A command's handler takes
the parsed arguments and returns the process exit code.
"""

from __future__ import annotations

import argparse
import importlib
import json
import os
import signal
import sys

from stepmpc.config import ConfigError
from stepmpc.link import LinkError
from stepmpc.lmpc_library import LibraryNotBuilt

COMMAND_MODULES = [
    "stepmpc.app.commands",
    "stepmpc.codegen.cli",
    "stepmpc.sim.cli",
    "stepmpc.runtime.cli",
    "stepmpc.app.session",
    "stepmpc.app.benches",
    "stepmpc.experiments.cli",
]


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="stepmpc",
        description="Humanoid walking with footstep adaptation via linear MPC (Ding et al. 2022).",
    )
    parser.add_argument("--config", metavar="DIR", default=None,
                        help="configuration directory (default: $STEPMPC_CONFIG, else the shipped configuration: "
                             "the checkout's config/ or the installed package's; `stepmpc config init DIR` "
                             "copies it to edit)")
    parser.add_argument("--set", metavar="SECTION.KEY=VALUE", action="append", default=[], dest="overrides",
                        help="override a configuration value (TOML syntax, repeatable), e.g. "
                             "--set gait.adaptive_frequency.enabled=false; processes a session starts inherit it")
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for module_name in COMMAND_MODULES:
        importlib.import_module(module_name).register(subparsers)
    return parser


def main(argv: list[str] | None = None) -> int:
    if hasattr(signal, "SIGPIPE"):
        signal.signal(signal.SIGPIPE, signal.SIG_DFL)  # `stepmpc ... | head` ends quietly
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        if args.overrides:
            from stepmpc.config import OVERRIDES_ENV, active_overrides, parse_override

            for text in args.overrides:
                parse_override(text)
            os.environ[OVERRIDES_ENV] = json.dumps(active_overrides() + args.overrides)
        return int(args.func(args) or 0)
    except ConfigError as err:
        print(f"stepmpc: configuration error: {err}", file=sys.stderr)
        return 2
    except (LibraryNotBuilt, LinkError) as err:
        print(f"stepmpc: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("stepmpc: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
