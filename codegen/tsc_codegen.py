"""The task-space controller's part of `stepmpc codegen` (its stages, run by `pipeline`):

    build_function -> input_parts (into the manifest's input hash) -> emit (CasADi QP data, DAQP,
        C API, dims header) -> verify_dimensions

The TSC of eq. (14) (Ding et al. 2022, sec. III-A; `stepmpc.runtime.tsc`) as plain C: one CasADi
SX function of the state (q, v) and the reference p (`stepmpc.tsc_abi`) that composes the robot's
full-body terms (`full_body.full_body_terms`: H, C, CoM and sole kinematics from the URDF) with
the QP's costs and rows (`tsc_formulation.build_tsc_qp`), emitted under its own prefix
(`stepmpc_tsc_casadi.c`) beside the hand-written API (`c/stepmpc_tsc.[ch]`), which solves the QP
with DAQP (`third_party/daqp`, vendored unmodified, copied into generated/daqp/). Units SI; world
frame x forward, y left, z up; q and v in Pinocchio's convention (`stepmpc.model`).
"""

from __future__ import annotations

import hashlib
import json
import shutil
from pathlib import Path

import numpy as np

from stepmpc.config import Config
from stepmpc.config.tsc import generated_settings, generated_settings_digest
from stepmpc.model import SIDES, RobotModel, urdf_text
from stepmpc.tsc_abi import constraint_blocks, decision_blocks, parameter_blocks, size

from .c_header import define_array, offset_defines

CODEGEN_DIR = Path(__file__).resolve().parent
C_TEMPLATES = CODEGEN_DIR / "c"
DAQP_DIR = CODEGEN_DIR / "third_party" / "daqp"
DAQP_SOURCE_NAME = "codegen/third_party/daqp"  # DAQP_DIR by its checkout path, as the manifest names it
PREFIX = "stepmpc_tsc"
HEADERS = ("stepmpc_tsc.h",)
C_SOURCES = ("stepmpc_tsc.c", "tsc_test.c", "solvers_test.c")
# The sources whose content shapes the TSC's output, by their checkout paths (with the vendored
# DAQP files, `daqp_files`).
SOURCES = [
    "codegen/full_body.py", "codegen/tsc_formulation.py", "codegen/tsc_codegen.py", "core/tsc_abi.py",
    "core/line_foot.py", *(f"codegen/c/{name}" for name in HEADERS + C_SOURCES),
]
# The composed function's outputs, in the order stepmpc_tsc.c binds them. DAQP reads A row-major,
# and CasADi writes a dense matrix column-major: the function gives A^T, whose column-major
# storage is A's row-major one.
OUTPUTS = ("P", "f", "A_T", "l", "u", "tau_map", "tau_offset")


def daqp_files() -> list[str]:
    """The vendored DAQP files, by their checkout paths, sorted."""
    return sorted(f"{DAQP_SOURCE_NAME}/{path.relative_to(DAQP_DIR).as_posix()}"
                  for path in DAQP_DIR.rglob("*") if path.is_file())


def build_function(config: Config, model: RobotModel):
    """The SX function "stepmpc_tsc_casadi_qp_data"(q (nq), v (nv), p) -> P (n x n, symmetric),
    f (n), A_T (n x m: A transposed), l, u (m), tau_map (n_j x n), tau_offset (n_j): the QP of
    `tsc_formulation` (its q_cost is f here) on the full-body terms of `model`, at the state
    (q, v) and reference p; tau = tau_map z + tau_offset."""
    import casadi as ca

    from .full_body import full_body_terms
    from .tsc_formulation import FUNCTION_NAME, build_tsc_qp, kinematic_terms

    terms = full_body_terms(model)
    qp = build_tsc_qp(model, config.tsc)
    q = ca.SX.sym("q", model.nq)
    v = ca.SX.sym("v", model.nv)
    p = ca.SX.sym("p", size(parameter_blocks(model.n_joints)))
    kinematics = terms(q=q, v=v)
    data = qp(**{name: kinematics[name] for name in kinematic_terms(model.nv)}, q=q, v=v, p=p)
    outputs = [data["P"], data["q_cost"], data["A"].T, data["l"], data["u"], data["tau_map"], data["tau_offset"]]
    return ca.Function(FUNCTION_NAME, [q, v, p], outputs, ["q", "v", "p"], list(OUTPUTS), {"cse": True})


def _sha256(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def model_record(model: RobotModel) -> dict:
    """What the full-body terms read from the robot model, beyond config.robot itself (the URDF
    and the armature are derived from it by `stepmpc.model`): a change there changes the C."""
    frames = model.model.frames
    soles = {side: frames[model.feet[side].sole].placement for side in SIDES}
    return {
        "urdf": urdf_text(model.robot),
        "armature": [repr(float(a)) for a in model.model.armature],
        "soles": {side: [repr(float(x)) for x in np.concatenate([s.translation, s.rotation.ravel()])]
                  for side, s in soles.items()},
    }


def input_parts(config: Config, model: RobotModel) -> dict[str, str]:
    """The TSC's entries of the manifest's inputs: its settings, the robot model it reads and the
    vendored DAQP files (the sources in SOURCES are hashed by `pipeline`)."""
    from stepmpc.paths import source_file

    return {
        "config.tsc": _sha256(json.dumps(generated_settings(config.tsc), sort_keys=True).encode()),
        "tsc.robot_model": _sha256(json.dumps(model_record(model), sort_keys=True).encode()),
        **{f"source:{name}": _sha256(source_file(name).read_bytes()) for name in daqp_files()},
    }


def dimensions(model: RobotModel) -> dict[str, int]:
    nj = model.n_joints
    return {"n_joints": nj, "n_parameters": size(parameter_blocks(nj)), "n_variables": size(decision_blocks(nj)),
            "n_constraints": size(constraint_blocks(nj))}


def dims_header(fn, config: Config, model: RobotModel, record: dict) -> str:
    from .tsc_formulation import TSC_INFINITY

    nj = model.n_joints
    dims = dimensions(model)
    daqp = config.tsc.solver.daqp
    lines = [
        "/* Dimensions, layout and settings of the generated TSC (written by `stepmpc codegen`; do not edit).",
        f" * Input hash {record['input_hash']}. */",
        "#ifndef STEPMPC_TSC_DIMS_H", "#define STEPMPC_TSC_DIMS_H", "",
        f"#define STEPMPC_TSC_NQ {model.nq}          /* configuration q */",
        f"#define STEPMPC_TSC_NV {model.nv}          /* velocity v, acceleration qdd */",
        f"#define STEPMPC_TSC_NJ {nj}          /* actuated joints, torques */",
        f"#define STEPMPC_TSC_NP {dims['n_parameters']}         /* reference parameters p */",
        f"#define STEPMPC_TSC_NZ {dims['n_variables']}          /* QP variables */",
        f"#define STEPMPC_TSC_NC {dims['n_constraints']}          /* QP constraint rows */",
        f"#define STEPMPC_TSC_INFINITY {TSC_INFINITY!r}  /* the bound of a free side (DAQP's DAQP_INF) */",
        "/* DAQP's settings (config/tsc.toml [solver.daqp]) */",
        f"#define STEPMPC_TSC_DAQP_PRIMAL_TOL {daqp.primal_tol!r}",
        f"#define STEPMPC_TSC_DAQP_ITER_LIMIT {daqp.max_iter}",
        "/* Effort limits, N m, actuated joint order (config/robot.toml) */",
        *define_array("STEPMPC_TSC_TAU_MAX", [j.effort_limit for j in model.robot.actuated_joints]),
        "/* stepmpc.config.tsc.generated_settings_digest of the settings this was generated from */",
        f'#define STEPMPC_TSC_SETTINGS_DIGEST "{generated_settings_digest(config.robot, config.tsc)}"',
        "", "/* Offsets into the parameter vector p (stepmpc/tsc_abi.py) */",
    ]
    lines += offset_defines("STEPMPC_TSC_P", parameter_blocks(nj).values())
    lines += ["", "/* Offsets into the decision vector z */"]
    lines += offset_defines("STEPMPC_TSC_Z", decision_blocks(nj).values())
    lines += ["", "/* First row and row count of each constraint block of A */"]
    for b in constraint_blocks(nj).values():
        lines += [f"#define STEPMPC_TSC_ROWS_{b.name.upper()} {b.offset}",
                  f"#define STEPMPC_TSC_NROWS_{b.name.upper()} {b.shape[0]}"]
    lines += ["", "/* Work sizes of the CasADi function */",
              f"#define STEPMPC_TSC_CASADI_SZ_ARG {fn.sz_arg()}", f"#define STEPMPC_TSC_CASADI_SZ_RES {fn.sz_res()}",
              f"#define STEPMPC_TSC_CASADI_SZ_IW {fn.sz_iw()}", f"#define STEPMPC_TSC_CASADI_SZ_W {fn.sz_w()}",
              "", "#endif", ""]
    return "\n".join(lines)


def emit(fn, config: Config, model: RobotModel, record: dict, target: Path) -> None:
    """Write the TSC's files into the generated tree `target` (whose include/ and src/ exist)."""
    import casadi as ca

    gen = ca.CodeGenerator(f"{PREFIX}_casadi.c", {"with_header": True, "casadi_int": "long long"})
    gen.add(fn)
    gen.generate(str(target / "src") + "/")
    for name in HEADERS:
        shutil.copy(C_TEMPLATES / name, target / "include")
    for name in C_SOURCES:
        shutil.copy(C_TEMPLATES / name, target / "src")
    (target / "include" / f"{PREFIX}_dims.h").write_text(dims_header(fn, config, model, record))
    shutil.copytree(DAQP_DIR, target / "daqp")


def verify_dimensions(fn, model: RobotModel) -> None:
    """The function's inputs and outputs have the sizes the C API and the ABI give them (else the
    C would read and write past its buffers)."""
    dims = dimensions(model)
    n, m, nj = dims["n_variables"], dims["n_constraints"], dims["n_joints"]
    expected_in = {"q": (model.nq, 1), "v": (model.nv, 1), "p": (dims["n_parameters"], 1)}
    expected_out = {"P": (n, n), "f": (n, 1), "A_T": (n, m), "l": (m, 1), "u": (m, 1), "tau_map": (nj, n),
                    "tau_offset": (nj, 1)}
    for name, shape in expected_in.items():
        if fn.size_in(name) != shape:
            raise RuntimeError(f"TSC function input {name}: {fn.size_in(name)}, expected {shape}")
    for name, shape in expected_out.items():
        if fn.size_out(name) != shape or not fn.sparsity_out(name).is_dense():
            raise RuntimeError(f"TSC function output {name}: {fn.size_out(name)}, expected dense {shape}")
