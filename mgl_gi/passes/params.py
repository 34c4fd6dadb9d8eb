"""Pass parameters: declared, validated and turned into uniforms one way.

Every pass's `Params` is a frozen dataclass deriving from `PassParams`, its fields declared
with `param(default, check, uniform=...)`:

    @dataclass(frozen=True)
    class Params(PassParams):
        samples: int = param(8, integer(1, 64))           # a #define: not a uniform
        radius: float = param(0.5, positive, uniform=True)  # -> u_radius
        lam: float = param(2.0, at_least(0.0), uniform="u_lambda")

Construction validates every field (`__post_init__`): a bad value raises MglGiError in one
line, `<pass>.<field>: expected <what>, got <value>`, before any GL work. `uniforms()` gives
the fields marked `uniform` as {uniform name: value}, converted to the field's type.
"""
from __future__ import annotations

import math
import numbers
from dataclasses import dataclass, field, fields
from typing import Any, Callable, ClassVar

from ..errors import MglGiError

# A check takes the value and returns None when it is fine, else what was expected
# ("an integer in 1..64"): the message's middle.
Check = Callable[[Any], "str | None"]


def param(default, check: Check | None = None, *, uniform: bool | str = False):
    """A Params field: its default, its check, and whether (and as what) it is a uniform:
    True for `u_<field name>`, a string for another name, False for none."""
    return field(default=default, metadata={"check": check, "uniform": uniform})


def _real(v) -> bool:
    return isinstance(v, numbers.Real) and not isinstance(v, bool) and not math.isnan(v)


def integer(lo: int, hi: int | None = None) -> Check:
    """An int (not a bool) in lo..hi (hi None: no upper bound)."""
    what = f"an integer in {lo}..{hi}" if hi is not None else f"an integer >= {lo}"

    def check(v):
        ok = isinstance(v, numbers.Integral) and not isinstance(v, bool) and v >= lo and (hi is None or v <= hi)
        return None if ok else what
    return check


def positive(v) -> str | None:
    """A number > 0."""
    return None if _real(v) and v > 0 else "a number > 0"


def at_least(lo: float) -> Check:
    """A number >= lo."""
    def check(v):
        return None if _real(v) and v >= lo else f"a number >= {lo:g}"
    return check


def in_range(lo: float, hi: float, closed: bool = True) -> Check:
    """A number in [lo, hi] (closed) or [lo, hi)."""
    what = f"a number in [{lo:g}, {hi:g}{']' if closed else ')'}"

    def check(v):
        return None if _real(v) and lo <= v and (v <= hi if closed else v < hi) else what
    return check


def one_of(*choices: str) -> Check:
    """One of the given strings."""
    what = (" or ".join(repr(c) for c in choices) if len(choices) == 2
            else "one of " + ", ".join(choices))

    def check(v):
        return None if v in choices else what
    return check


def boolean(v) -> str | None:
    """True or False (not 0 or 1)."""
    return None if isinstance(v, bool) else "true or false"


@dataclass(frozen=True)
class PassParams:
    """Base of every pass's Params: validation at construction, uniforms from the fields."""

    owner: ClassVar[str] = ""          # the pass's name, set by RenderPass for its Params

    def __post_init__(self):
        for f in fields(self):
            check = f.metadata.get("check")
            if check is not None:
                expected = check(getattr(self, f.name))
                if expected is not None:
                    self.fail(f.name, expected)
        self.check()

    def check(self) -> None:
        """Checks between fields (override; call `fail` on a bad combination)."""

    def fail(self, name: str, expected: str, value: Any = None):
        """Raises the one-line error about field `name`."""
        value = getattr(self, name) if value is None else value
        raise MglGiError(f"{self.owner or type(self).__qualname__}.{name}: expected {expected}, got {value!r}")

    def uniforms(self) -> dict:
        """{uniform name: value} for the fields marked `uniform`, as the field's type (int/float)."""
        cached = self.__dict__.get("_uniforms")
        if cached is not None:              # frozen: computed once (every dispatch asks)
            return dict(cached)
        out = {}
        for f in fields(self):
            u = f.metadata.get("uniform")
            if not u:
                continue
            v = getattr(self, f.name)
            kind = f.type if isinstance(f.type, str) else getattr(f.type, "__name__", "")
            out[u if isinstance(u, str) else f"u_{f.name}"] = int(v) if kind in ("int", "bool") else float(v)
        object.__setattr__(self, "_uniforms", out)
        return dict(out)
