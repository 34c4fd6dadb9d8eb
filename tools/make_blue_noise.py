#!/usr/bin/env python
"""Writes the path tracer's blue-noise masks (mgl_gi/data/blue_noise_64.npy; mgl_gi/blue_noise.py).

    python tools/make_blue_noise.py [--out mgl_gi/data/blue_noise_64.npy]

Two 64 x 64 void-and-cluster rank arrays (seeds 1 and 2), uint16, row y, column x. The file
is shipped with the package, so every machine dithers with the same masks (a regenerated
one may differ where float rounding breaks a tie in the energy, which would change every
image); run this only to change the masks, and say why in the commit. Prints how blue each
mask is: its power at low spatial frequencies against white noise's.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402

from mgl_gi import blue_noise  # noqa: E402
from mgl_gi.io import atomic_write  # noqa: E402


def low_frequency_power(values: np.ndarray, radius: float = 0.125) -> float:
    """Mean power of the mean-free array at spatial frequencies below `radius` cycles a pixel,
    over that of white noise with the same variance (1: white; blue noise: far below)."""
    v = values - values.mean()
    power = np.abs(np.fft.fft2(v)) ** 2 / v.size
    fy, fx = np.meshgrid(np.fft.fftfreq(v.shape[0]), np.fft.fftfreq(v.shape[1]), indexing="ij")
    low = (np.hypot(fx, fy) < radius) & (np.hypot(fx, fy) > 0)
    return float(power[low].mean() / v.var())


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", type=Path, default=blue_noise.MASK_FILE)
    args = ap.parse_args(argv)
    ranks = blue_noise.make_masks()
    for c in range(ranks.shape[-1]):
        print(f"mask {c}: low-frequency power {low_frequency_power(ranks[..., c].astype(float)):.4f} of white noise's")
    args.out.parent.mkdir(parents=True, exist_ok=True)

    def save(tmp):
        with open(tmp, "wb") as f:
            np.save(f, ranks, allow_pickle=False)

    atomic_write(args.out, save)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
