"""README's wire format is the code's: the header's and the checksum trailer's layout, and for
every message kind its number, its size on the wire and each payload field's offset and type."""

import re

from stepmpc.config import REPO_ROOT
from stepmpc.messages import _DTYPES, CHECKSUM, HEADER, KINDS, MAGIC, SCHEMA_VERSION, wire_size

TYPES = {"<i8": "int64", "<f8": "float64", "|u1": "uint8"}


def readme_section() -> str:
    text = (REPO_ROOT / "README.md").read_text()
    start = text.index("### Messages and keys")
    return text[start:text.index("\n### ", start + 1)]


def documented_kinds() -> dict[str, tuple[int, int, str]]:
    rows = re.findall(r"^\| (\d+) \| (\w+) \| (\d+) \| (.+) \|$", readme_section(), re.M)
    return {name: (int(kind), int(size), fields) for kind, name, size, fields in rows}


def test_header_is_as_documented():
    assert HEADER.size == 32 and MAGIC == b"SMPC" and HEADER.format == "<4sHHHHIqd"
    assert f"schema version, uint16: {SCHEMA_VERSION}" in readme_section()
    assert CHECKSUM.format == "<I"
    assert "| 32 + payload size | 4 | CRC-32, uint32 (IEEE 802.3, as zlib's `crc32`) of every byte before it" \
        in readme_section()


def test_every_kind_is_documented_with_its_fields_offsets_and_types():
    documented = documented_kinds()
    assert set(documented) == {cls.__name__ for cls in KINDS}
    for cls, number in KINDS.items():
        dtype = _DTYPES[cls]
        fields = []
        for name in dtype.names:
            sub, offset = dtype.fields[name][0], dtype.fields[name][1] + HEADER.size
            shape = "".join(f"[{n}]" for n in sub.shape)
            fields.append(f"{offset} `{name}` {TYPES[sub.base.str]}{shape}")
        assert documented[cls.__name__] == (number, wire_size(cls), "; ".join(fields)), cls.__name__
