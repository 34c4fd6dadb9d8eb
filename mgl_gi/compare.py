"""`mgl-gi compare TEST REF [--json] [--hdr-flip] [--layer NAME]`: image-quality metrics of TEST against REF.

EXR, PNG or NPY in (mgl_gi.io.read_image: linear values; PNG is sRGB-decoded); of an EXR the
beauty (R, G, B) or the layer `--layer` names on both sides (`--test-layer`, `--ref-layer` on
one: e.g. `--ref-layer ViewLayer.Combined` for a Blender multilayer EXR). The numbers
are those of mgl_gi.metrics.compare (relMSE, RMSE, SMAPE on linear values; PSNR, SSIM, FLIP
on tone-mapped images) and, with --hdr-flip, mean HDR-FLIP. A file that cannot be read, or
images of different shapes, or a side whose pixels are mostly NaN/Inf, give one line on
stderr and exit code 2; a few NaN/Inf pixels are counted on both sides, scored as 0 and
named in a warning line. Without flip-evaluator (an optional package) FLIP is not
computed: the table says so and a warning line names the package (JSON: null, with
`flip_unavailable` giving the reason), instead of a NaN.

The lead wires this into mgl_gi/cli.py with `compare.add_parser(subparsers)`; the parser's
`func` default is `run`. It also runs alone: `python -m mgl_gi.compare TEST REF`.
"""
from __future__ import annotations

import argparse
import json
import math
import sys

ORDER = ("relmse", "rmse", "psnr", "ssim", "smape", "flip", "hdr_flip", "nonfinite", "nonfinite_test_pixels",
         "nonfinite_ref_pixels")
_DOC = {"relmse": "mean (x-y)^2/(y^2+0.01), linear", "rmse": "linear", "psnr": "dB, tone-mapped",
        "ssim": "tone-mapped", "smape": "linear", "flip": "mean LDR-FLIP, tone-mapped",
        "hdr_flip": "mean HDR-FLIP, linear", "nonfinite": "NaN/Inf values in TEST (set to 0)",
        "nonfinite_test_pixels": "pixels of TEST with a NaN/Inf channel (set to 0)",
        "nonfinite_ref_pixels": "pixels of REF with a NaN/Inf channel (set to 0)"}

FLIP_MISSING = "not computed: the optional package flip-evaluator is not installed (pip install flip-evaluator)"

#: More than this fraction of a side's pixels non-finite: not an image to score (exit 2).
MOSTLY_NONFINITE = 0.5


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Adds the `compare` subcommand to an argparse subparsers object."""
    p = subparsers.add_parser("compare", help="image-quality metrics of TEST against REF",
                              description=__doc__.split("\n\n")[0])
    _arguments(p)
    p.set_defaults(func=run)
    return p


def _arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("test", help="the image to score (EXR, PNG or NPY)")
    p.add_argument("ref", help="the reference image (EXR, PNG or NPY)")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of a table")
    p.add_argument("--hdr-flip", action="store_true", help="also compute mean HDR-FLIP on the linear images")
    p.add_argument("--layer", metavar="NAME",
                   help="compare this EXR layer of both files instead of the beauty R,G,B (e.g. noisy, albedo, "
                        "ViewLayer.Combined); docs/exr-layers.md lists mgl_gi's layers")
    p.add_argument("--test-layer", metavar="NAME", help="the layer of TEST only (overrides --layer for it)")
    p.add_argument("--ref-layer", metavar="NAME", help="the layer of REF only (overrides --layer for it)")


def compare_files(test: str, ref: str, hdr_flip: bool = False, test_layer: str | None = None,
                  ref_layer: str | None = None) -> dict:
    """The metrics of two image files (raises MglGiError or ValueError on bad input).

    Non-finite pixels (a NaN or Inf in any channel) are counted on both sides
    (`nonfinite_test_pixels`, `nonfinite_ref_pixels`) and scored as 0; a side whose pixels
    are mostly non-finite (> MOSTLY_NONFINITE) is refused with MglGiError."""
    import numpy as np

    from . import metrics
    from .errors import MglGiError
    from .io import read_image
    x, y = read_image(test, layer=test_layer), read_image(ref, layer=ref_layer)
    if x.ndim == 3 and x.shape[-1] == 4:
        x = x[..., :3]
    if y.ndim == 3 and y.shape[-1] == 4:
        y = y[..., :3]
    for path, a in ((test, x), (ref, y)):
        if a.ndim not in (2, 3) or a.size == 0:
            raise ValueError(f"{path}: expected an H x W or H x W x C image, found shape {_shape(a)}")
    if x.shape != y.shape:
        raise ValueError(f"{test} is {_shape(x)} but {ref} is {_shape(y)}: the images must have the same "
                         f"height, width and channels")
    bad = {}
    for side, path, a in (("test", test, x), ("ref", ref, y)):
        per_pixel = ~np.isfinite(a) if a.ndim == 2 else ~np.isfinite(a).all(axis=-1)
        bad[side] = int(np.count_nonzero(per_pixel))
        total = per_pixel.size
        if bad[side] > MOSTLY_NONFINITE * total:
            raise MglGiError(f"{path}: {bad[side]} of {total} pixels are NaN or infinite: not an image to "
                             f"{'score' if side == 'test' else 'score against'}")
    out = metrics.compare(x, y)
    if hdr_flip:
        out["hdr_flip"] = metrics.hdr_flip(x, y)
    if not metrics.FLIP_AVAILABLE:         # not a NaN: the metric was not computed
        for k in ("flip", "hdr_flip"):
            if k in out:
                out[k] = None
        out["flip_unavailable"] = FLIP_MISSING
    out["nonfinite_test_pixels"], out["nonfinite_ref_pixels"] = bad["test"], bad["ref"]
    return out


def _shape(a) -> str:
    """'90x160x3 (H x W x C)' or '90x160 (H x W, one channel)'."""
    dims = "x".join(map(str, a.shape))
    return f"{dims} (H x W, one channel)" if a.ndim == 2 else (f"{dims} (H x W x C)" if a.ndim == 3 else dims)


def _fmt(v) -> str:
    if v is None:
        return "n/a"
    if isinstance(v, int):
        return str(v)
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "nan"
    if isinstance(v, float) and math.isinf(v):
        return "inf" if v > 0 else "-inf"
    return f"{v:.6g}"


def format_table(values: dict) -> str:
    """A two-column text table, metrics in a fixed order."""
    missing = values.get("flip_unavailable")
    rows = [(k, _fmt(values[k]), missing if (values[k] is None and missing) else _DOC[k])
            for k in ORDER if k in values]
    w0, w1 = max(len(r[0]) for r in rows), max(len(r[1]) for r in rows)
    return "\n".join(f"{k:<{w0}}  {v:>{w1}}  {d}" for k, v, d in rows)


def _json_safe(values: dict) -> dict:
    # JSON has no NaN/Infinity: null, and psnr of identical images as the string "inf".
    out = {}
    for k, v in values.items():
        if isinstance(v, float) and not math.isfinite(v):
            out[k] = None if math.isnan(v) else ("inf" if v > 0 else "-inf")
        else:
            out[k] = v
    return out


def run(args) -> int:
    """Runs `compare` for parsed arguments; returns the exit code (0, or 2 on bad input)."""
    from .errors import MglGiError
    try:
        layer = getattr(args, "layer", None)
        values = compare_files(args.test, args.ref, hdr_flip=getattr(args, "hdr_flip", False),
                               test_layer=getattr(args, "test_layer", None) or layer,
                               ref_layer=getattr(args, "ref_layer", None) or layer)
    except (MglGiError, ValueError, OSError) as e:
        print(f"mgl-gi compare: {' '.join(str(e).split())}", file=sys.stderr)
        return 2
    for side, path in (("test", args.test), ("ref", args.ref)):
        n = values[f"nonfinite_{side}_pixels"]
        if n:
            print(f"mgl-gi compare: warning: {path}: {n} pixel{'s' * (n != 1)} with NaN or Inf (scored as 0)",
                  file=sys.stderr)
    if values.get("flip_unavailable"):
        print(f"mgl-gi compare: warning: FLIP {values['flip_unavailable']}", file=sys.stderr)
    if args.json:
        print(json.dumps({"test": args.test, "ref": args.ref, **_json_safe(values)}))
    else:
        print(format_table(values))
    return 0


def main(argv=None) -> int:
    from .options import OneLineParser, run_guarded
    p = OneLineParser(prog="mgl-gi compare", description=__doc__.split("\n\n")[0])
    _arguments(p)
    return run_guarded(run, p.parse_args(argv), "mgl-gi compare")


if __name__ == "__main__":
    sys.exit(main())
