"""ROS 2 message definitions as rosbag2 writes them into MCAP schemas, read from the installed interface files.

The ROS wheels install every package's ``.msg`` text and its type description (with the ``RIHS01_`` type
hash) under ``<prefix>/share/<pkg>/msg/``. A ``ros2msg`` schema is the type's own text followed, for each
dependency (depth first, each once), by a line of 80 ``=``, a line ``MSG: pkg/Type`` and that type's text.
Reading files keeps this ROS-free (no rclpy needed), so bags can be written and checked anywhere.
"""

from __future__ import annotations

import json
import os
import re
import sys
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

PRIMITIVES = {
    "bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16", "int32", "uint32",
    "int64", "uint64", "string", "wstring",
}
SEPARATOR = "=" * 80


class MessageDefinitionError(LookupError):
    """A message type's interface files cannot be found or read."""


def share_dirs() -> list[Path]:
    """Where interface files live: AMENT_PREFIX_PATH entries, then this interpreter's prefix."""
    out = []
    for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep):
        if p:
            out.append(Path(p) / "share")
    out.append(Path(sys.prefix) / "share")
    return out


def _split(type_name: str) -> tuple[str, str]:
    """'std_msgs/msg/Int32MultiArray' or 'std_msgs/Int32MultiArray' -> ('std_msgs', 'Int32MultiArray')."""
    parts = type_name.split("/")
    if len(parts) == 3 and parts[1] == "msg":
        return parts[0], parts[2]
    if len(parts) == 2:
        return parts[0], parts[1]
    raise MessageDefinitionError(f"'{type_name}' is not a message type name like pkg/msg/Type")


def _file(pkg: str, name: str, ext: str) -> Path:
    for d in share_dirs():
        f = d / pkg / "msg" / f"{name}.{ext}"
        if f.is_file():
            return f
    raise MessageDefinitionError(f"no {name}.{ext} for package '{pkg}' under {', '.join(str(d) for d in share_dirs())}")


def _dependencies(pkg: str, text: str) -> list[tuple[str, str]]:
    deps = []
    for raw in text.splitlines():
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        ftype = line.split()[0]
        if "=" in line.split(None, 1)[-1] and line.split()[1].isupper():
            continue  # a constant
        base = re.sub(r"\[.*\]$", "", ftype)
        base = re.sub(r"<=\d+$", "", base)
        if base in PRIMITIVES:
            continue
        if "/" in base:
            dp, dn = base.split("/")[0], base.split("/")[-1]
        elif base == "Header":
            dp, dn = "std_msgs", "Header"
        else:
            dp, dn = pkg, base
        if (dp, dn) not in deps:
            deps.append((dp, dn))
    return deps


@dataclass(frozen=True)
class MessageDefinition:
    type_name: str  # pkg/msg/Type
    text: str  # the ros2msg schema text
    type_hash: str  # RIHS01_...


@lru_cache(maxsize=None)
def definition(type_name: str) -> MessageDefinition:
    pkg, name = _split(type_name)
    own = _file(pkg, name, "msg").read_text()
    parts = [own.rstrip("\n")]
    seen: list[tuple[str, str]] = []

    def walk(p: str, n: str, text: str) -> None:
        for dp, dn in _dependencies(p, text):
            if (dp, dn) in seen or (dp, dn) == (pkg, name):
                continue
            seen.append((dp, dn))
            dep_text = _file(dp, dn, "msg").read_text()
            parts.append(f"{SEPARATOR}\nMSG: {dp}/{dn}\n{dep_text.rstrip(chr(10))}")
            walk(dp, dn, dep_text)

    walk(pkg, name, own)
    try:
        desc = json.loads(_file(pkg, name, "json").read_text())
        hashes = {h["type_name"]: h["hash_string"] for h in desc["type_hashes"]}
        type_hash = hashes[f"{pkg}/msg/{name}"]
    except (KeyError, ValueError) as exc:
        raise MessageDefinitionError(f"{pkg}/msg/{name}: no type hash in its .json description ({exc})") from None
    return MessageDefinition(f"{pkg}/msg/{name}", "\n".join(parts) + "\n", type_hash)
