"""`stepmpc codegen`: config + robot model -> plain C for the LMPC and the TSC, as a pipeline of
named stages.

    check_consistency -> build_functions (LMPC) and tsc_codegen.build_function (TSC)
        -> manifest (input hash incl. tool versions)
        -> emit_c (LMPC: CasADi QP data + SRB model, OSQP embedded solver, C API; TSC: CasADi QP
           data on the full-body terms, DAQP's sources, C API; one CMake project for both)
        -> verify_pattern (LMPC), tsc_codegen.verify_dimensions (TSC)

Everything is written into a staging directory and then swapped for generated/, so a stale file
can never survive a regeneration. Output is deterministic: identical inputs give byte-identical
files (OSQP's timestamp is stripped; the OSQP setup uses a fixed, seeded generic problem).
`check()` recomputes the input hash without emitting anything and compares it with the manifest.
"""

from __future__ import annotations

import hashlib
import json
import re
import shutil
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from stepmpc.config import Config, to_plain
from stepmpc.config.lmpc import RUNTIME_FIELDS
from stepmpc.model import RobotModel
from stepmpc.paths import MANIFEST, source_file

from . import tsc_codegen
from .c_header import define_array, offset_defines

C_TEMPLATES = Path(__file__).resolve().parent / "c"
PREFIX = "stepmpc_lmpc"
# The condensed LMPC solver's hand-written C (copied into generated/src as they are).
CONDENSED_C_SOURCES = ("lmpc_condense.h", "lmpc_condense.c", "stepmpc_lmpc_condensed.h", "stepmpc_lmpc_condensed.c")
# Every source whose content shapes the output; editing one makes generated/ stale. Named by
# their checkout paths (the manifest's keys), read where this installation holds them. The TSC's
# are tsc_codegen's (its vendored DAQP files are among its input_parts).
SOURCES = [
    "codegen/formulation.py", "codegen/scaling.py", "codegen/pipeline.py", "codegen/c_header.py", "core/lmpc_abi.py",
    "codegen/c/stepmpc_lmpc.h", "codegen/c/stepmpc_lmpc.c", "codegen/c/lmpc_test.c", "codegen/c/problem_file.h",
    *(f"codegen/c/{name}" for name in CONDENSED_C_SOURCES),
    "codegen/c/CMakeLists.txt", "codegen/c/toolchain-aarch64.cmake", *tsc_codegen.SOURCES,
]
# OSQP's emitted files we keep (its Makefile, setup.py, Python bindings and demo are dropped).
OSQP_KEEP = ("src", "inc", "osqp_configure.h", f"{PREFIX}_osqp_workspace.c", f"{PREFIX}_osqp_workspace.h")
SETUP_SEED = 20220101


class StaleError(RuntimeError):
    """generated/ does not match the current inputs."""


def _sha256(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def tool_versions() -> dict[str, str]:
    """The versions of what writes the C: CasADi, OSQP's code generator, and the rigid-body
    algorithms (adam) and rotations (liecasadi) that build the TSC's full-body terms."""
    from importlib.metadata import version

    import casadi
    import osqp

    return {"casadi": casadi.__version__, "osqp": osqp.__version__, "adam-robotics": version("adam-robotics"),
            "liecasadi": version("liecasadi")}


# --- stage 1 ---------------------------------------------------------------------------------
def check_consistency(config: Config):
    """The rigid body of eq. (3) from the robot model, checked; config is already validated."""
    from stepmpc.model import RobotModel

    from .formulation import RigidBody

    body = RigidBody.from_robot_model(RobotModel(config.robot))
    eig = np.linalg.eigvalsh(body.inertia)
    if not (body.mass > 0.0 and eig[0] > 0.0):
        raise ValueError(f"robot model gives mass {body.mass} kg, inertia eigenvalues {eig} kg m^2")
    return body


# --- stage 2 ---------------------------------------------------------------------------------
def build_functions(config: Config, body):
    """The QP of `formulation`, equilibrated once (`scaling`) at the setup problem."""
    import dataclasses

    from . import scaling
    from .formulation import OSQP_INFINITY, build_qp

    fn = build_qp(config.lmpc, body)
    big_p, q, big_a, _, _ = osqp_setup_data(fn, setup_parameters(config, body))
    ruiz = scaling.ruiz(big_p, q, big_a, config.lmpc.osqp.scaling)
    return dataclasses.replace(fn, qp_data=scaling.apply(fn.qp_data, ruiz, OSQP_INFINITY),
                               z_scale=fn.z_scale * ruiz.d, cost_scale=fn.cost_scale * ruiz.c)


# --- stage 3 ---------------------------------------------------------------------------------
def codegen_lmpc_settings(cfg) -> dict:
    """The LMPC config the generated code depends on: all of it but `RUNTIME_FIELDS`."""
    return {k: v for k, v in to_plain(cfg).items() if k not in RUNTIME_FIELDS}


def input_record(config: Config, body, model: RobotModel) -> dict:
    """Everything the output depends on, with the hash of each part and of the whole."""
    parts = {
        **tsc_codegen.input_parts(config, model),
        "config.lmpc": _sha256(json.dumps(codegen_lmpc_settings(config.lmpc), sort_keys=True).encode()),
        "config.robot": _sha256(json.dumps(to_plain(config.robot), sort_keys=True).encode()),
        "rigid_body": _sha256(json.dumps([repr(body.mass), repr(body.com_height),
                                          [repr(v) for v in body.inertia.ravel()]]).encode()),
        **{f"source:{name}": _sha256(source_file(name).read_bytes()) for name in SOURCES},
        **{f"tool:{k}": v for k, v in tool_versions().items()},
    }
    return {"input_hash": _sha256(json.dumps(parts, sort_keys=True).encode()), "inputs": parts}


# --- stage 4 ---------------------------------------------------------------------------------
def setup_parameters(config: Config, body) -> np.ndarray:
    """The problem OSQP is set up with: standing at the nominal CoM height, walking forward at
    0.3 m/s, one step at stage N/2 on flat ground. OSQP keeps the Ruiz scaling computed here for
    every later update, so it must be a representative problem, not an arbitrary one."""
    from stepmpc.lmpc_abi import parameter_blocks, size

    n = config.lmpc.horizon
    blocks = parameter_blocks(n)
    p = np.zeros(size(blocks))
    ts = config.lmpc.nominal_ts
    x_t = np.zeros(15)
    x_t[2], x_t[6], x_t[13] = body.com_height, 0.3, 0.1
    ref = np.tile(x_t, (n, 1))
    ref[:, 0] = 0.3 * ts * np.arange(1, n + 1)
    p[blocks["x_t"].slice] = x_t
    p[blocks["x_lin"].slice] = np.tile(x_t, n)  # every stage about x_t and the weight (the paper's)
    p[blocks["u_lin"].slice] = np.tile([0.0, 0.0, body.mass * 9.81, 0.0, 0.0, 0.0], n)
    p[blocks["x_ref"].slice] = ref.ravel()
    p[blocks["eta"].offset + n // 2] = 1.0
    p[blocks["ts"].slice] = ts
    p[blocks["plane_normal"].slice] = [0.0, 0.0, 1.0]
    p[blocks["nominal_steps"].slice] = [0.15, -0.1, 0.0, 0.3, 0.1, 0.0]
    p[blocks["foot_lengths"].slice] = [config.robot.foot.heel_length, config.robot.foot.toe_length]
    return p


def _dims_header(fn, horizon: int, rho: float, record: dict) -> str:
    from stepmpc.lmpc_abi import N_INPUT, N_STATE, decision_blocks, parameter_blocks

    lines = [
        "/* Dimensions and layout of the generated LMPC (written by `stepmpc codegen`; do not edit).",
        f" * Input hash {record['input_hash']}. */",
        "#ifndef STEPMPC_LMPC_DIMS_H", "#define STEPMPC_LMPC_DIMS_H", "",
        f"#define STEPMPC_LMPC_N {horizon}          /* horizon */",
        f"#define STEPMPC_LMPC_NX {N_STATE}", f"#define STEPMPC_LMPC_NU {N_INPUT}",
        f"#define STEPMPC_LMPC_NP {fn.n_parameters}         /* parameters */",
        f"#define STEPMPC_LMPC_NZ {fn.n_variables}         /* QP variables */",
        f"#define STEPMPC_LMPC_NC {fn.n_constraints}         /* QP constraints */",
        f"#define STEPMPC_LMPC_NNZ_P {fn.p_sparsity.nnz()}", f"#define STEPMPC_LMPC_NNZ_A {fn.a_sparsity.nnz()}",
        f"#define STEPMPC_LMPC_RHO {rho!r}  /* OSQP's configured initial rho */",
        "/* Physical z = STEPMPC_LMPC_Z_SCALE * QP z; physical cost = QP cost / STEPMPC_LMPC_COST_SCALE */",
        f"#define STEPMPC_LMPC_COST_SCALE {float(fn.cost_scale)!r}",
        *define_array("STEPMPC_LMPC_Z_SCALE", fn.z_scale, per_line=4),
        "", "/* Offsets into the parameter vector p */",
    ]
    lines += offset_defines("STEPMPC_LMPC_P", parameter_blocks(horizon).values())
    lines += ["", "/* Offsets into the decision vector z */"]
    lines += offset_defines("STEPMPC_LMPC_Z", decision_blocks(horizon).values())
    lines += ["", "/* First row and row count of each constraint block of A */"]
    for name, (first, count) in fn.row_blocks.items():
        lines += [f"#define STEPMPC_LMPC_ROWS_{name.upper()} {first}",
                  f"#define STEPMPC_LMPC_NROWS_{name.upper()} {count}"]
    work = [(f.sz_arg(), f.sz_res(), f.sz_iw(), f.sz_w()) for f in (fn.qp_data, fn.dynamics, fn.discrete)]
    lines += ["", "/* Work sizes of the CasADi functions (the largest of the three) */",
              f"#define STEPMPC_LMPC_CASADI_SZ_ARG {max(w[0] for w in work)}",
              f"#define STEPMPC_LMPC_CASADI_SZ_RES {max(w[1] for w in work)}",
              f"#define STEPMPC_LMPC_CASADI_SZ_IW {max(w[2] for w in work)}",
              f"#define STEPMPC_LMPC_CASADI_SZ_W {max(w[3] for w in work)}",
              "", "#endif", ""]
    return "\n".join(lines)


def _emit_casadi(fn, src: Path) -> None:
    import casadi as ca

    gen = ca.CodeGenerator(f"{PREFIX}_casadi.c", {"with_header": True, "casadi_int": "long long"})
    for f in (fn.qp_data, fn.dynamics, fn.discrete):
        gen.add(f)
    gen.generate(str(src) + "/")


def osqp_setup_data(fn, p: np.ndarray):
    """(P, q, A, l, u) as scipy CSC at parameters p, every structural nonzero kept (also the ones
    that are numerically zero at p: osqp-python keeps explicit zeros, `verify_pattern` checks)."""
    import scipy.sparse as sp

    values = fn.qp_data(p=p)

    def csc(name):
        s = fn.qp_data.sparsity_out(name)
        data = np.asarray(values[name].nonzeros(), float)
        return sp.csc_matrix((data, np.asarray(s.row()), np.asarray(s.colind())), shape=s.shape)

    return (csc("P"), np.asarray(values["q"]).ravel(), csc("A"),
            np.asarray(values["l"]).ravel(), np.asarray(values["u"]).ravel())


def osqp_settings(cfg) -> dict:
    """The config's OSQP settings as osqp-python keywords. Polishing is not in embedded mode;
    OSQP's scaling is off because the QP data come equilibrated (`scaling`, `osqp.scaling` Ruiz
    iterations at codegen), so eps_abs/eps_rel apply to the equilibrated QP."""
    s = cfg.osqp
    return dict(rho=s.rho, sigma=s.sigma, alpha=s.alpha, eps_abs=s.eps_abs, eps_rel=s.eps_rel,
                eps_prim_inf=s.eps_prim_inf, eps_dual_inf=s.eps_dual_inf, max_iter=s.max_iter,
                check_termination=s.check_termination, scaling=0, adaptive_rho=s.adaptive_rho,
                adaptive_rho_interval=s.adaptive_rho_interval, warm_starting=s.warm_starting,
                polishing=False, verbose=False)


def _emit_osqp(fn, config: Config, body, target: Path) -> None:
    import osqp

    solver = osqp.OSQP()
    solver.setup(*osqp_setup_data(fn, setup_parameters(config, body)), **osqp_settings(config.lmpc))
    with tempfile.TemporaryDirectory() as tmp:
        solver.codegen(tmp, prefix=f"{PREFIX}_osqp_", parameters="matrices", force_rewrite=True, compile=False)
        target.mkdir(parents=True)
        for name in OSQP_KEEP:
            source = Path(tmp) / name
            if source.is_dir():
                shutil.copytree(source, target / name)
            else:
                shutil.copy2(source, target / name)
    # OSQP stamps the time into its files; generated output must depend on the inputs only.
    for path in sorted(target.rglob("*")):
        if path.is_file():
            text = path.read_text()
            stripped = re.sub(r"autogenerated by OSQP on [^\n]*", "autogenerated by OSQP (stepmpc codegen)", text)
            if stripped != text:
                path.write_text(stripped)


def emit_c(fn, tsc_fn, config: Config, body, model: RobotModel, record: dict, target: Path) -> None:
    """Write the whole generated/ tree into the empty directory `target` (`tsc_fn`: the TSC's
    function, `tsc_codegen.build_function`)."""
    cfg = config.lmpc
    (target / "include").mkdir(parents=True)
    (target / "src").mkdir()
    _emit_casadi(fn, target / "src")
    _emit_osqp(fn, config, body, target / "osqp")
    shutil.copy(C_TEMPLATES / "stepmpc_lmpc.h", target / "include")
    (target / "include" / "stepmpc_lmpc_dims.h").write_text(_dims_header(fn, cfg.horizon, cfg.osqp.rho, record))
    # tsc_test.c includes problem_file.h too
    for name in ("stepmpc_lmpc.c", "lmpc_test.c", "problem_file.h", *CONDENSED_C_SOURCES):
        shutil.copy(C_TEMPLATES / name, target / "src")
    tsc_codegen.emit(tsc_fn, config, model, record, target)
    for name in ("CMakeLists.txt", "toolchain-aarch64.cmake"):
        shutil.copy(C_TEMPLATES / name, target)


# --- stage 5 ---------------------------------------------------------------------------------
def _c_array(text: str, name: str) -> list[int]:
    match = re.search(rf"{name}\[\d+\] = \{{([^}}]*)\}}", text)
    if not match:
        raise RuntimeError(f"{name} not found in the OSQP workspace")
    return [int(v) for v in match.group(1).replace(",", " ").split()]


def verify_pattern(fn, target: Path) -> None:
    """OSQP's stored CSC pattern equals the one CasADi writes its nonzeros in (else the solver
    would silently put values in the wrong places)."""
    text = (target / "osqp" / f"{PREFIX}_osqp_workspace.c").read_text()
    for name in ("P", "A"):
        s = fn.qp_data.sparsity_out(name)
        osqp_p = _c_array(text, f"{PREFIX}_osqp_data_{name}_csc_p")
        osqp_i = _c_array(text, f"{PREFIX}_osqp_data_{name}_csc_i")
        if osqp_p != list(s.colind()) or osqp_i != list(s.row()):
            raise RuntimeError(f"OSQP's {name} pattern differs from CasADi's")


def output_hashes(target: Path) -> dict[str, str]:
    return {str(p.relative_to(target)): _sha256(p.read_bytes())
            for p in sorted(target.rglob("*")) if p.is_file() and p.name != MANIFEST}


@dataclass(frozen=True)
class Report:
    n_variables: int
    n_constraints: int
    nnz_p: int
    nnz_a: int
    n_parameters: int
    tsc: dict[str, int]  # tsc_codegen.dimensions
    seconds: float
    input_hash: str
    size_bytes: int

    def text(self) -> str:
        return (f"stepmpc codegen: LMPC {self.n_variables} variables, {self.n_constraints} constraints, "
                f"nnz(P) {self.nnz_p}, nnz(A) {self.nnz_a}, {self.n_parameters} parameters; TSC "
                f"{self.tsc['n_variables']} variables, {self.tsc['n_constraints']} constraints (dense), "
                f"{self.tsc['n_parameters']} parameters; {self.size_bytes / 1e3:.0f} kB in {self.seconds:.1f} s "
                f"(input hash {self.input_hash[:12]})")


def generate(config: Config, output: Path) -> Report:
    """Run every stage and replace `output` by the freshly generated tree."""
    start = time.perf_counter()
    body = check_consistency(config)
    model = RobotModel(config.robot)
    fn = build_functions(config, body)
    tsc_fn = tsc_codegen.build_function(config, model)
    tsc_codegen.verify_dimensions(tsc_fn, model)
    record = input_record(config, body, model)
    output = Path(output)
    output.parent.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(prefix=".generated-", dir=output.parent))
    try:
        tree = staging / "tree"
        emit_c(fn, tsc_fn, config, body, model, record, tree)
        verify_pattern(fn, tree)
        manifest = {**record, "dimensions": {
            "horizon": config.lmpc.horizon, "n_parameters": fn.n_parameters, "n_variables": fn.n_variables,
            "n_constraints": fn.n_constraints, "nnz_P": fn.p_sparsity.nnz(), "nnz_A": fn.a_sparsity.nnz(),
            "tsc": tsc_codegen.dimensions(model)},
            "outputs": output_hashes(tree)}
        (tree / MANIFEST).write_text(json.dumps(manifest, indent=2, sort_keys=True) + "\n")
        if output.exists():
            shutil.rmtree(output)
        tree.rename(output)
    finally:
        shutil.rmtree(staging, ignore_errors=True)
    size = sum(p.stat().st_size for p in output.rglob("*") if p.is_file())
    return Report(fn.n_variables, fn.n_constraints, fn.p_sparsity.nnz(), fn.a_sparsity.nnz(), fn.n_parameters,
                  tsc_codegen.dimensions(model), time.perf_counter() - start, record["input_hash"], size)


def read_manifest(output: Path) -> dict:
    path = Path(output) / MANIFEST
    if not path.exists():
        raise StaleError(f"{path} is missing: run `stepmpc codegen`")
    return json.loads(path.read_text())


def check(config: Config, output: Path) -> str:
    """Raise StaleError naming what changed if `output` is not what `generate` would write for
    the current inputs (or was edited by hand); return the input hash otherwise."""
    manifest = read_manifest(output)
    record = input_record(config, check_consistency(config), RobotModel(config.robot))
    if record["input_hash"] != manifest["input_hash"]:
        changed = sorted(k for k, v in record["inputs"].items() if manifest["inputs"].get(k) != v)
        changed += sorted(set(manifest["inputs"]) - set(record["inputs"]))
        raise StaleError(f"{output} is stale: changed input(s) {', '.join(changed)}; run `stepmpc codegen`")
    actual = output_hashes(Path(output))
    edited = sorted(k for k in set(actual) | set(manifest["outputs"]) if actual.get(k) != manifest["outputs"].get(k))
    if edited:
        raise StaleError(f"{output} was modified after generation: {', '.join(edited[:5])}; run `stepmpc codegen`")
    return record["input_hash"]
