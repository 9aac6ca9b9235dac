"""An experiment directory's manifest (`experiment.json`): which experiment, the command that
made it, the machine it ran on and the code version, so a report can say where a figure came from.
Tables are Markdown, written by `markdown_table`."""

from __future__ import annotations

import json
import os
import platform
import shlex
import subprocess
import sys
from pathlib import Path
from typing import Any

from stepmpc import __version__
from stepmpc.paths import REPO_ROOT

MANIFEST = "experiment.json"


def machine() -> dict[str, Any]:
    """Host name, CPU model, core count, OS and Python version of this machine."""
    cpu = platform.processor()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return {"host": platform.node(), "cpu": cpu or "unknown", "cores": os.cpu_count(),
            "os": f"{platform.system()} {platform.release()}", "python": platform.python_version()}


def code_version() -> str:
    """The checkout's commit, with '+dirty' when files differ from it ('unknown' outside git); an
    installed package's version ('stepmpc 0.1.0'), where git would find whatever repository the
    environment happens to sit in."""
    if REPO_ROOT is None:
        return f"stepmpc {__version__}"
    try:
        commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=REPO_ROOT, capture_output=True,
                                text=True, check=True).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=REPO_ROOT,
                               capture_output=True, text=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"
    return commit + ("+dirty" if dirty else "")


def command_line() -> str:
    """This process's command line as a user would type it (`stepmpc ...` for the CLI)."""
    return "stepmpc " + shlex.join(sys.argv[1:])


def write_manifest(out_dir: Path, experiment: str, settings: dict[str, Any], figures: dict[str, Any],
                   command: str | None = None) -> Path:
    """Write `<out_dir>/experiment.json`: experiment name, settings, the command line (default:
    this process's), machine, code version and the experiment's figures (its table as data)."""
    path = Path(out_dir) / MANIFEST
    path.write_text(json.dumps({
        "experiment": experiment, "settings": settings,
        "command": command or command_line(),
        "machine": machine(), "code_version": code_version(), "figures": figures,
    }, indent=2) + "\n")
    return path


def read_manifest(out_dir: Path) -> dict[str, Any]:
    path = Path(out_dir) / MANIFEST
    if not path.exists():
        raise FileNotFoundError(f"{out_dir} holds no {MANIFEST}: not an experiment directory")
    return json.loads(path.read_text())


def fmt(value: Any, digits: int = 2) -> str:
    """A table cell: None as a dash, floats rounded, booleans yes/no."""
    if value is None:
        return "-"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, float):
        return f"{value:.{digits}f}"
    return str(value)


def markdown_table(headers: list[str], rows: list[list[Any]]) -> str:
    lines = ["| " + " | ".join(headers) + " |", "|" + "---|" * len(headers)]
    lines += ["| " + " | ".join(fmt(cell) for cell in row) + " |" for row in rows]
    return "\n".join(lines) + "\n"
