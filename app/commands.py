"""Core subcommands: `stepmpc model`, `stepmpc config show`, `stepmpc config init` and
`stepmpc link certs`."""

from __future__ import annotations

import argparse
import json
import shutil
import sys
from pathlib import Path

import numpy as np

from stepmpc.config import load_config, load_section, to_plain
from stepmpc.paths import default_config_dir

MASS_TOLERANCE_REL = 1e-6
COM_TOLERANCE_M = 1e-4


def register(subparsers: argparse._SubParsersAction) -> None:
    model = subparsers.add_parser(
        "model", help="robot figures from Pinocchio and PyBullet side by side; non-zero exit if they disagree")
    model.add_argument("--json", action="store_true", help="print one JSON object instead of a table")
    model.set_defaults(func=run_model)

    config = subparsers.add_parser("config", help="configuration tools")
    config_sub = config.add_subparsers(dest="config_command", metavar="ACTION", required=True)
    show = config_sub.add_parser("show", help="print the resolved, validated configuration as JSON")
    show.add_argument("section", nargs="?", default=None, help="only this section (e.g. robot)")
    show.set_defaults(func=run_config_show)
    init = config_sub.add_parser("init", help="copy the default configuration into DIR to edit "
                                              "(then --config DIR or STEPMPC_CONFIG=DIR)")
    init.add_argument("directory", metavar="DIR", help="a new or empty directory")
    init.set_defaults(func=run_config_init)

    link = subparsers.add_parser("link", help="the Zenoh link's security")
    link_sub = link.add_subparsers(dest="link_command", metavar="ACTION", required=True)
    certs = link_sub.add_parser("certs", help="make a CA and the hardware's, runtime's and observer's certificates "
                                              "in DIR (mutual TLS; then [link] certificates = \"DIR\")")
    certs.add_argument("directory", metavar="DIR", help="where to write them (created)")
    certs.add_argument("--hardware-host", action="append", default=None, metavar="NAME",
                       help="a DNS name or IP address the runtime connects to the hardware by (repeatable; "
                            "default localhost and 127.0.0.1)")
    certs.add_argument("--days", type=int, default=365, help="validity in days (default 365)")
    certs.set_defaults(func=run_link_certs)


def run_link_certs(args) -> int:
    from stepmpc.link_certs import DEFAULT_HOSTS, make_certificates

    try:
        written = make_certificates(args.directory, tuple(args.hardware_host or DEFAULT_HOSTS), args.days)
    except (ValueError, OSError) as err:
        print(f"stepmpc link certs: {err}", file=sys.stderr)
        return 2
    for path in written:
        print(path)
    return 0


def compare_engines(robot) -> dict:
    """Mass (kg), nominal-stance CoM (m, world), composite inertia about the CoM (kg m^2, world
    axes), joint limits and foot contact points, each from Pinocchio and from PyBullet."""
    import pybullet

    from stepmpc.model import RobotModel
    from stepmpc.sim.body import PybulletBody

    model = RobotModel(robot)
    q = model.nominal_configuration
    client = pybullet.connect(pybullet.DIRECT)
    try:
        body = PybulletBody(robot, client)
        body.set_state(q[:3], q[3:7], q[7:])
        pb = dict(mass=body.total_mass(), com=body.com(), inertia=body.composite_inertia(),
                  joints=body.joint_limits(), contacts=body.contact_points_in_world())
    finally:
        pybullet.disconnect(client)
    pin = dict(mass=model.total_mass, com=model.com(q), inertia=model.composite_inertia(q),
               joints=model.joint_limits(), contacts=model.contact_points_in_world(q))
    mass_rel = abs(pin["mass"] - pb["mass"]) / pin["mass"]
    com_err = float(np.max(np.abs(pin["com"] - pb["com"])))
    joints_equal = all(
        a["name"] == b["name"] and abs(a["lower"] - b["lower"]) < 1e-12 and abs(a["upper"] - b["upper"]) < 1e-12
        for a, b in zip(pin["joints"], pb["joints"])) and len(pin["joints"]) == len(pb["joints"])
    contact_err = max(float(np.max(np.abs(pin["contacts"][k] - pb["contacts"][k]))) for k in pin["contacts"])
    return dict(
        pinocchio=pin, pybullet=pb, base_height=float(q[2]),
        mass_rel_error=mass_rel, com_error_m=com_err,
        inertia_error=float(np.max(np.abs(pin["inertia"] - pb["inertia"]))),
        contact_error_m=contact_err, joints_equal=joints_equal,
        agree=bool(mass_rel <= MASS_TOLERANCE_REL and com_err <= COM_TOLERANCE_M and joints_equal
                   and contact_err <= COM_TOLERANCE_M),
    )


def _jsonable(obj):
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, dict):
        return {k: _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list):
        return [_jsonable(v) for v in obj]
    return obj


def run_model(args) -> int:
    from stepmpc.model import RobotModel

    robot = load_config(args.config).robot
    result = compare_engines(robot)
    if args.json:
        print(json.dumps(_jsonable(result), indent=2))
        return 0 if result["agree"] else 1
    pin, pb = result["pinocchio"], result["pybullet"]

    def row(label, a, b, fmt="{:.6f}"):
        print(f"  {label:<34} {fmt.format(a):>14} {fmt.format(b):>14}")

    print(f"robot {robot.name}: floating base + {len(pin['joints'])} actuated joints")
    print(f"  {'':<34} {'Pinocchio':>14} {'PyBullet':>14}")
    row("total mass [kg]", pin["mass"], pb["mass"])
    for i, axis in enumerate("xyz"):
        row(f"nominal-stance CoM {axis} [m]", pin["com"][i], pb["com"][i])
    print(f"  base height in the nominal stance: {result['base_height']:.4f} m "
          f"(CoM height {pin['com'][2]:.4f} m)")
    model = RobotModel(robot)
    print(f"  widest sideways step (a straight leg at the nominal base height, sole to sole): "
          f"{model.lateral_reach:.3f} m")
    forward, backward = model.sagittal_reach()
    print(f"  a straight leg reaches the ground {forward:.3f} m ahead of and {backward:.3f} m behind the nominal "
          f"CoM, {model.stride_reach:.3f} m sole to sole fore-aft (at the nominal base height)")
    print("  composite inertia about the CoM, world axes [kg m^2]:")
    for i in range(3):
        a = " ".join(f"{v:9.5f}" for v in pin["inertia"][i])
        b = " ".join(f"{v:9.5f}" for v in pb["inertia"][i])
        print(f"    {a}   |   {b}")
    print(f"  {'joint':<20} {'lower':>7} {'upper':>7} {'vel':>6} {'effort':>7} {'rotor':>8}   PyBullet lower/upper")
    for a, b in zip(pin["joints"], pb["joints"]):
        print(f"  {a['name']:<20} {a['lower']:7.3f} {a['upper']:7.3f} {a['velocity']:6.1f} {a['effort']:7.1f} "
              f"{a['rotor_inertia']:8.5f}   {b['lower']:7.3f} {b['upper']:7.3f}")
    print("  foot contact points in the nominal stance [m] (Pinocchio | PyBullet):")
    for key in pin["contacts"]:
        a = " ".join(f"{v:8.4f}" for v in pin["contacts"][key])
        b = " ".join(f"{v:8.4f}" for v in pb["contacts"][key])
        print(f"    {key:<12} {a}   |   {b}")
    verdict = "agree" if result["agree"] else "DISAGREE"
    print(f"engines {verdict}: mass {result['mass_rel_error']:.1e} relative (limit {MASS_TOLERANCE_REL:.0e}), "
          f"CoM {result['com_error_m']:.1e} m (limit {COM_TOLERANCE_M:.0e}), contact points "
          f"{result['contact_error_m']:.1e} m, joints {'equal' if result['joints_equal'] else 'differ'}")
    return 0 if result["agree"] else 1


def run_config_show(args) -> int:
    if args.section is None:
        sections = load_config(args.config).sections
    else:
        sections = {args.section: load_section(args.section, args.config)}
    print(json.dumps({name: to_plain(value) for name, value in sections.items()}, indent=2))
    return 0


def init_config(directory: Path) -> list[Path]:
    """Copy every file of the default configuration (scenarios included) into `directory`, which
    must be new or empty; return the copies. ValueError naming the directory otherwise."""
    directory = Path(directory)
    if directory.exists() and not directory.is_dir():
        raise ValueError(f"{directory} exists and is not a directory")
    if directory.is_dir() and any(directory.iterdir()):
        raise ValueError(f"{directory} is not empty; give a new or empty directory")
    # copyfile, not copy2: an installed package's files may be read-only, the user's copy must not be.
    shutil.copytree(default_config_dir(), directory, copy_function=shutil.copyfile, dirs_exist_ok=True)
    return sorted(p for p in directory.rglob("*") if p.is_file())


def run_config_init(args) -> int:
    try:
        copied = init_config(Path(args.directory))
    except ValueError as err:
        print(f"stepmpc config init: {err}", file=sys.stderr)
        return 2
    except OSError as err:
        print(f"stepmpc config init: cannot write {args.directory}: {err.strerror}", file=sys.stderr)
        return 2
    print(f"stepmpc config init: {len(copied)} files of the default configuration ({default_config_dir()}) "
          f"copied to {args.directory}; use it with --config {args.directory} or STEPMPC_CONFIG={args.directory}")
    return 0
