"""Every pass's Params is validated one way (mgl_gi/passes/params.py): at construction, each
field by its own check, one-line MglGiError naming `<pass>.<field>`; uniforms come from the
fields. No GL here."""
from __future__ import annotations

from dataclasses import fields

import re

import pytest

from mgl_gi.errors import MglGiError
from mgl_gi.passes.params import PassParams
from mgl_gi.pipeline import DENOISERS, build_passes


def _pass_classes():
    classes = {}
    for d in DENOISERS:
        if d == "oidn":
            from mgl_gi.passes.oidn import Oidn      # its Params needs no pyoidn
            classes["oidn"] = Oidn
            continue
        for p in build_passes(d):
            classes[p.name] = type(p)
    return classes


PASSES = _pass_classes()
FIELDS = [(name, f.name) for name, cls in PASSES.items() for f in fields(cls.Params)]


def test_every_pass_has_params_with_a_check_on_every_field():
    assert {"prepass", "pathtrace", "ssao", "ssdo", "rnlm_temporal", "rnlm_spatial", "svgf_temporal",
            "svgf_variance", "svgf_atrous", "oidn", "compose"} <= set(PASSES)
    for name, cls in PASSES.items():
        assert issubclass(cls.Params, PassParams), name
        assert cls.Params.owner == name or not fields(cls.Params), name
        cls.Params()                                  # the defaults are valid
        unchecked = [f.name for f in fields(cls.Params) if f.metadata.get("check") is None]
        assert not unchecked, f"{name}: fields without a check: {unchecked}"


@pytest.mark.parametrize("pass_name,field", FIELDS, ids=[f"{p}.{f}" for p, f in FIELDS])
def test_a_bad_value_is_a_one_line_error_naming_the_pass_and_field(pass_name, field):
    cls = PASSES[pass_name].Params
    default = getattr(cls(), field)
    bad = "no-such-choice" if isinstance(default, str) else "text"   # no field takes arbitrary text
    with pytest.raises(MglGiError) as e:
        cls(**{field: bad})
    msg = str(e.value)
    assert msg.startswith(f"{pass_name}.{field}: expected ") and repr(bad) in msg and "\n" not in msg, msg


@pytest.mark.parametrize("pass_name,kw,words", [
    ("prepass", {"mesh_primary": "rays"}, "prepass.mesh_primary: expected one of auto, raster, ray"),
    ("svgf_atrous", {"iterations": 2, "feedback_tap": 2}, "svgf_atrous.feedback_tap: expected an iteration in [0, iterations) = [0, 2), got 2"),
    ("svgf_temporal", {"alpha": 1.5}, "svgf_temporal.alpha: expected a number in [0, 1]"),
    ("svgf_variance", {"radius": -1}, "svgf_variance.radius: expected an integer in 0..16"),
    ("ssao", {"samples": 0}, "ssao.samples: expected an integer in 1..64, got 0"),
    ("rnlm_temporal", {"normal_tol": 1.0}, "rnlm_temporal.normal_tol: expected a number in [0, 1)"),
    ("rnlm_temporal", {"reuse_history": 1}, "rnlm_temporal.reuse_history: expected true or false, got 1"),
    ("rnlm_spatial", {"k": float("nan")}, "rnlm_spatial.k: expected a number > 0, got nan"),
    ("oidn", {"quality": "best"}, "oidn.quality: expected one of high, balanced, fast, got 'best'"),
])
def test_known_messages(pass_name, kw, words):
    with pytest.raises(MglGiError, match=re.escape(words)):
        PASSES[pass_name].Params(**kw)


def test_uniforms_come_from_the_fields():
    from mgl_gi.passes.rnlm_temporal import RnlmTemporal
    from mgl_gi.passes.svgf_variance import SvgfVariance
    u = RnlmTemporal.Params(lam=3).uniforms()
    assert u["u_lambda"] == 3.0 and isinstance(u["u_lambda"], float)      # a renamed uniform, as float
    assert "u_lam" not in u and "u_search_radius" not in u                 # defines are not uniforms
    v = SvgfVariance.Params(radius=2).uniforms()
    assert v["u_radius"] == 2 and isinstance(v["u_radius"], int)


def test_a_pass_takes_only_its_own_params():
    from mgl_gi.passes.ssao import Ssao
    from mgl_gi.passes.ssdo import Ssdo
    with pytest.raises(MglGiError, match="ssao: parameters must be Ssao.Params, got Params"):
        Ssao(Ssdo.Params())
