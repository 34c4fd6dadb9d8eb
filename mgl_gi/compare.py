"""`mgl-gi compare TEST REF [--json] [--hdr-flip]`: image-quality metrics of TEST against REF.

EXR, PNG or NPY in (mgl_gi.io.read_image: linear values; PNG is sRGB-decoded). The numbers
are those of mgl_gi.metrics.compare (relMSE, RMSE, SMAPE on linear values; PSNR, SSIM, FLIP
on tone-mapped images) and, with --hdr-flip, mean HDR-FLIP. A file that cannot be read, or
images of different sizes, give one line on stderr and exit code 2.

The lead wires this into mgl_gi/cli.py with `compare.add_parser(subparsers)`; the parser's
`func` default is `run`. It also runs alone: `python -m mgl_gi.compare TEST REF`.
"""
from __future__ import annotations

import argparse
import json
import math
import sys

ORDER = ("relmse", "rmse", "psnr", "ssim", "smape", "flip", "hdr_flip", "nonfinite")
_DOC = {"relmse": "mean (x-y)^2/(y^2+0.01), linear", "rmse": "linear", "psnr": "dB, tone-mapped",
        "ssim": "tone-mapped", "smape": "linear", "flip": "mean LDR-FLIP, tone-mapped",
        "hdr_flip": "mean HDR-FLIP, linear", "nonfinite": "NaN/Inf values in TEST (set to 0)"}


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


def compare_files(test: str, ref: str, hdr_flip: bool = False) -> dict:
    """The metrics of two image files (raises MglGiError or ValueError on bad input)."""
    from . import metrics
    from .io import read_image
    x, y = read_image(test), read_image(ref)
    if x.ndim == 3 and x.shape[-1] == 4:
        x = x[..., :3]
    if y.ndim == 3 and y.shape[-1] == 4:
        y = y[..., :3]
    if x.shape != y.shape:
        raise ValueError(f"{test} is {'x'.join(map(str, x.shape))} but {ref} is {'x'.join(map(str, y.shape))}: "
                         f"the images must have the same size")
    out = metrics.compare(x, y)
    if hdr_flip:
        out["hdr_flip"] = metrics.hdr_flip(x, y)
    return out


def _fmt(v) -> str:
    if isinstance(v, int):
        return str(v)
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "nan"
    if isinstance(v, float) and math.isinf(v):
        return "inf" if v > 0 else "-inf"
    return f"{v:.6g}"


def format_table(values: dict) -> str:
    """A two-column text table, metrics in a fixed order."""
    rows = [(k, _fmt(values[k]), _DOC[k]) for k in ORDER if k in values]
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
        values = compare_files(args.test, args.ref, hdr_flip=getattr(args, "hdr_flip", False))
    except (MglGiError, ValueError, OSError) as e:
        print(f"mgl-gi compare: {' '.join(str(e).split())}", file=sys.stderr)
        return 2
    if args.json:
        print(json.dumps({"test": args.test, "ref": args.ref, **_json_safe(values)}))
    else:
        print(format_table(values))
    return 0


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="mgl-gi compare", description=__doc__.split("\n\n")[0])
    _arguments(p)
    return run(p.parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
