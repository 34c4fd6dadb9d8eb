"""A small GLSL preprocessor: nested #include with guards, #define injection, #line mapping.

moderngl's own includes do not nest. Here `#include "lib/x.glsl"` is resolved
against the glsl/ folder, recursively; each file is included once (an implicit
include guard, like `#pragma once`); `#line` directives keep compile errors
pointing at the right file and line. GLSL's `#line` takes a source-string
number, not a name, so each file gets a number and `SourceMap` turns the
numbers in a driver's error log back into file names.
"""
from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path

from ..errors import ShaderError
from ..resources import glsl_dir

_INCLUDE = re.compile(r'^\s*#\s*include\s+"([^"]+)"\s*$')
_VERSION = re.compile(r"^\s*#\s*version\b")


@dataclass
class SourceMap:
    files: list[str] = field(default_factory=list)   # index = GLSL source-string number

    def number(self, name: str) -> int:
        if name not in self.files:
            self.files.append(name)
        return self.files.index(name)

    def explain(self, log: str) -> str:
        """Rewrites `0:12(3)` / `0(12)` style locations in a driver log to `file.glsl:12`."""
        def sub(mo):
            idx, line = int(mo.group(1)), mo.group(2)
            name = self.files[idx] if idx < len(self.files) else f"<source {idx}>"
            return f"{name}:{line}"
        log = re.sub(r"\b(\d+):(\d+)\(\d+\)", sub, log)     # Mesa: 0:12(3)
        return re.sub(r"\b(\d+)\((\d+)\)", sub, log)         # NVIDIA: 0(12)


def _format_define(name: str, value) -> str:
    if value is True or value is None:
        value = 1
    if isinstance(value, float):
        value = repr(value)
    return f"#define {name} {value}"


def preprocess(stage_file: str, defines: dict | None = None, version: int = 430,
               root: Path | None = None) -> tuple[str, SourceMap]:
    """Expands a stage shader into one GLSL source string.

    `stage_file` is relative to glsl/ (e.g. "pathtrace.glsl"). Returns the
    source and the SourceMap that names its files.
    """
    root = Path(root) if root else glsl_dir()
    smap = SourceMap()
    out = [f"#version {version}"]
    for name, value in sorted((defines or {}).items()):
        out.append(_format_define(name, value))
    seen: set[Path] = set()
    _expand(root, root / stage_file, stage_file, out, smap, seen, stack=[])
    return "\n".join(out) + "\n", smap


def _expand(root: Path, path: Path, shown: str, out: list[str], smap: SourceMap,
            seen: set[Path], stack: list[str]):
    path = path.resolve()
    if path in seen:                       # include guard: every file once
        return
    if not path.is_file():
        where = f" (included from {stack[-1]})" if stack else ""
        raise ShaderError(f"GLSL file not found: {shown}{where}")
    seen.add(path)
    number = smap.number(shown)
    lines = path.read_text().splitlines()
    out.append(f"#line 1 {number}")
    for i, line in enumerate(lines, start=1):
        if _VERSION.match(line):
            out.append("")                 # the preprocessor writes the one #version
            continue
        mo = _INCLUDE.match(line)
        if mo:
            target = mo.group(1)
            _expand(root, root / target, target, out, smap, seen, stack + [f"{shown}:{i}"])
            out.append(f"#line {i + 1} {number}")
        else:
            out.append(line)
