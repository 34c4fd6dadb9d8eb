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


GENERATED = "generated/"    # includes under this name come from `files` (mgl_gi/scene/codegen.py)


def preprocess(stage_file: str, defines: dict | None = None, version: int = 430,
               root: Path | None = None, files: dict[str, str] | None = None) -> tuple[str, SourceMap]:
    """Expands a stage shader into one GLSL source string.

    `stage_file` is relative to glsl/ (e.g. "pathtrace.glsl"). `files` gives generated
    sources by include name (`#include "generated/x.glsl"`); such an include that `files`
    does not name expands to nothing (the including code guards it by a define). Returns
    the source and the SourceMap that names its files.
    """
    root = Path(root) if root else glsl_dir()
    smap = SourceMap()
    out = [f"#version {version}"]
    for name, value in sorted((defines or {}).items()):
        out.append(_format_define(name, value))
    seen: set = set()
    _expand(root, root / stage_file, stage_file, out, smap, seen, stack=[], files=files or {})
    return "\n".join(out) + "\n", smap


def _expand(root: Path, path: Path, shown: str, out: list[str], smap: SourceMap,
            seen: set, stack: list[str], files: dict[str, str]):
    if shown.startswith(GENERATED):
        if shown in seen:
            return
        seen.add(shown)
        lines = files.get(shown, "").splitlines()
    else:
        path = path.resolve()
        if path in seen:                       # include guard: every file once
            return
        if not path.is_file():
            where = f" (included from {stack[-1]})" if stack else ""
            raise ShaderError(f"GLSL file not found: {shown}{where}")
        seen.add(path)
        lines = path.read_text().splitlines()
    number = smap.number(shown)
    out.append(f"#line 1 {number}")
    for i, line in enumerate(lines, start=1):
        if _VERSION.match(line):
            out.append("")                 # the preprocessor writes the one #version
            continue
        mo = _INCLUDE.match(line)
        if mo:
            target = mo.group(1)
            _expand(root, root / target, target, out, smap, seen, stack + [f"{shown}:{i}"], files)
            out.append(f"#line {i + 1} {number}")
        else:
            out.append(line)


# ------------------------------------------------------------- conditional compilation ----
# Which lines of a preprocessed source the driver compiles: enough of the C preprocessor's
# #if/#ifdef/#ifndef/#elif/#else/#endif, #define and #undef to say which declarations a
# variant holds (StageProgram asks which OUTPUT()s are active: the fragment entry attaches
# exactly those). An #if it cannot evaluate is a ShaderError, never a guess.

_DIRECTIVE = re.compile(r"^\s*#\s*(\w+)\s*(.*?)\s*$")
_TOKEN = re.compile(r"\s*(defined|\d+[uU]?|[A-Za-z_]\w*|&&|\|\||==|!=|<=|>=|[()!<>+\-*/%])")


def _object_macro(text: str):
    """(name, value) of `#define NAME value` (value '' when none), None for a function-like macro."""
    mo = re.match(r"(\w+)(\(?)\s*(.*)$", text)
    if not mo or mo.group(2):
        return None
    return mo.group(1), mo.group(3).split("//")[0].strip()


def _evaluate(expr: str, macros: dict[str, str], depth: int = 0) -> int:
    expr = expr.split("//")[0].strip()
    pos, out = 0, []
    while pos < len(expr):
        mo = _TOKEN.match(expr, pos)
        if not mo:
            raise ShaderError(f"#if {expr}: cannot evaluate this expression")
        tok, pos = mo.group(1), mo.end()
        if tok == "defined":
            m2 = re.compile(r"\s*\(\s*(\w+)\s*\)|\s+(\w+)").match(expr, pos)
            if not m2:
                raise ShaderError(f"#if {expr}: cannot evaluate this expression")
            out.append("1" if (m2.group(1) or m2.group(2)) in macros else "0")
            pos = m2.end()
        elif tok[0].isdigit():
            out.append(tok.rstrip("uU"))
        elif tok[0].isalpha() or tok[0] == "_":
            value = macros.get(tok)
            if value is None or value == "":
                out.append("0")
            elif depth > 16:
                raise ShaderError(f"#if {expr}: macro {tok} expands too deep")
            else:
                out.append(str(_evaluate(value, macros, depth + 1)))
        else:
            out.append({"&&": " and ", "||": " or ", "!": " not ", "/": "//"}.get(tok, tok))
    try:
        return int(eval("".join(out) or "0", {"__builtins__": {}}, {}))
    except Exception:
        raise ShaderError(f"#if {expr}: cannot evaluate this expression") from None


def active_lines(source: str) -> list[str]:
    """The lines of `source` (as `preprocess` returns it, defines injected) that are not
    excluded by a conditional directive; directives themselves are left out."""
    macros: dict[str, str] = {}
    stack: list[list[bool]] = []     # [this branch taken, some branch of the group taken, parent active]
    active, out = True, []
    for line in source.splitlines():
        mo = _DIRECTIVE.match(line)
        if not mo:
            if active:
                out.append(line)
            continue
        word, rest = mo.group(1), mo.group(2)
        if word in ("if", "ifdef", "ifndef"):
            if not active:
                taken = False
            elif word == "if":
                taken = bool(_evaluate(rest, macros))
            else:
                taken = (rest.split()[0] in macros) == (word == "ifdef")
            stack.append([taken, taken, active])
        elif word in ("elif", "else"):
            if not stack:
                raise ShaderError(f"#{word} without #if")
            group = stack[-1]
            parent = group[2]
            taken = parent and not group[1] and (word == "else" or bool(_evaluate(rest, macros)))
            group[0], group[1] = taken, group[1] or taken
        elif word == "endif":
            if not stack:
                raise ShaderError("#endif without #if")
            stack.pop()
        elif active and word == "define":
            macro = _object_macro(rest)
            if macro:
                macros[macro[0]] = macro[1]
            else:
                macros[re.match(r"\w+", rest).group(0)] = ""
        elif active and word == "undef":
            macros.pop(rest.split()[0], None)
        active = all(g[0] for g in stack)
    return out
