"""Message definitions as rosbag2 stores them, from the installed ``share/<pkg>/msg`` files.

A schema is the type's full ``.msg`` text followed by every type it depends on, each once,
depth-first with the dependencies of one type in sorted order, each introduced by a line of 80
``=`` and ``MSG: pkg/Type``. Dependencies and the type hash (``RIHS01_...``) come from the
``.json`` type description installed next to the ``.msg``.
"""

from __future__ import annotations

import functools
import json
import os
import sys
from pathlib import Path

from gp3_ros.core.errors import InputError

_SEPARATOR = "=" * 80


def _share_roots() -> list[Path]:
    roots = [Path(p) / "share" for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep)
             if p]
    roots.append(Path(sys.prefix) / "share")
    return roots


def _split(type_name: str) -> tuple[str, str]:
    """``pkg/msg/Type`` or ``pkg/Type`` -> (pkg, Type)."""
    parts = type_name.split("/")
    if len(parts) == 3 and parts[1] == "msg":
        return parts[0], parts[2]
    if len(parts) == 2:
        return parts[0], parts[1]
    raise InputError(f"message type {type_name!r} is not of the form pkg/msg/Type")


@functools.lru_cache(maxsize=None)
def _files(type_name: str) -> tuple[str, dict]:
    pkg, name = _split(type_name)
    for root in _share_roots():
        msg = root / pkg / "msg" / f"{name}.msg"
        if msg.is_file():
            desc = root / pkg / "msg" / f"{name}.json"
            data = json.loads(desc.read_text()) if desc.is_file() else {}
            return msg.read_text(), data
    raise InputError(f"message type {type_name!r}: no {pkg}/msg/{name}.msg under "
                     f"{', '.join(str(r) for r in _share_roots())}")


def _direct_dependencies(type_name: str) -> list[str]:
    _, data = _files(type_name)
    desc = data.get("type_description_msg", {}).get("type_description", {})
    deps = {f["type"]["nested_type_name"] for f in desc.get("fields", [])
            if f["type"].get("nested_type_name")}
    return sorted(deps)


def message_definition(type_name: str) -> str:
    """The ``ros2msg`` schema text of ``type_name`` (``pkg/msg/Type``)."""
    text, _ = _files(type_name)
    seen: set[str] = {_canonical(type_name)}
    parts = [text.rstrip("\n")]

    def visit(t: str) -> None:
        for dep in _direct_dependencies(t):
            c = _canonical(dep)
            if c in seen:
                continue
            seen.add(c)
            pkg, name = _split(dep)
            parts.append(f"{_SEPARATOR}\nMSG: {pkg}/{name}\n{_files(dep)[0].rstrip(chr(10))}")
            visit(dep)

    visit(type_name)
    return "\n".join(parts) + "\n"


def _canonical(type_name: str) -> str:
    pkg, name = _split(type_name)
    return f"{pkg}/msg/{name}"


def type_hash(type_name: str) -> str:
    """The REP 2011 type hash ``RIHS01_<sha256>`` of ``type_name`` ("" when not installed)."""
    _, data = _files(type_name)
    want = _canonical(type_name)
    for h in data.get("type_hashes", []):
        if h.get("type_name") == want:
            return h.get("hash_string", "")
    return ""
