"""#define lines shared by the generated C headers of the LMPC (`pipeline`) and the TSC
(`tsc_codegen`): arrays of doubles and the offsets of a vector's named blocks."""

from __future__ import annotations

from collections.abc import Iterable


def define_array(name: str, values: Iterable[float], per_line: int = 6) -> list[str]:
    """`#define NAME { v0, v1, ... }` over several lines, `per_line` values a line, each the
    shortest repr that reads back to the same double."""
    values = [repr(float(v)) for v in values]
    return [f"#define {name} {{ \\", *[f"    {', '.join(values[i:i + per_line])}, \\"
                                      for i in range(0, len(values), per_line)], "}"]


def offset_defines(prefix: str, blocks: Iterable) -> list[str]:
    """`#define PREFIX_NAME offset  /* shape */` for each block (`stepmpc.lmpc_abi.Block`-like:
    name, offset, shape) of a packed vector."""
    return [f"#define {prefix}_{b.name.upper()} {b.offset}  /* {b.shape} */" for b in blocks]
