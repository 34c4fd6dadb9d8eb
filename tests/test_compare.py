"""`mgl-gi compare`: the numbers of mgl_gi.metrics.compare, as a table or JSON; bad input -> one line, exit 2."""
from __future__ import annotations

import argparse
import json

import numpy as np
import pytest

from mgl_gi import compare as C
from mgl_gi import metrics
from mgl_gi.io import write_image


def _images(tmp_path, ext=".npy"):
    rng = np.random.default_rng(0)
    ref = rng.uniform(0.0, 1.0, (12, 16, 3)).astype(np.float32)
    test = (ref + rng.normal(0.0, 0.05, ref.shape)).astype(np.float32)
    t, r = tmp_path / f"test{ext}", tmp_path / f"ref{ext}"
    write_image(t, test)
    write_image(r, ref)
    return t, r, test, ref


def test_json_equals_the_library(tmp_path, capsys):
    t, r, test, ref = _images(tmp_path)
    assert C.main([str(t), str(r), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    lib = metrics.compare(test, ref)
    for k in ("relmse", "rmse", "psnr", "ssim", "smape", "flip"):
        assert out[k] == pytest.approx(lib[k], rel=1e-12)     # the same function on the same arrays
    assert out["nonfinite"] == 0


def test_table_lists_every_metric(tmp_path, capsys):
    t, r, _, _ = _images(tmp_path, ".exr")
    assert C.main([str(t), str(r), "--hdr-flip"]) == 0
    text = capsys.readouterr().out
    for k in ("relmse", "rmse", "psnr", "ssim", "smape", "flip", "hdr_flip", "nonfinite"):
        assert any(line.startswith(k + " ") for line in text.splitlines()), k


def test_identical_images_json_is_valid(tmp_path, capsys):
    t, r, _, _ = _images(tmp_path)
    assert C.main([str(r), str(r), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)              # strict JSON: no NaN/Infinity literals
    assert out["psnr"] == "inf" and out["relmse"] == 0.0


@pytest.mark.parametrize("case", ["missing", "size_mismatch", "bad_extension", "corrupt"])
def test_bad_input_is_one_line_exit_2(tmp_path, capsys, case):
    t, r, _, _ = _images(tmp_path)
    if case == "missing":
        args = [str(tmp_path / "nope.exr"), str(r)]
    elif case == "size_mismatch":
        small = tmp_path / "small.npy"
        np.save(small, np.zeros((4, 4, 3), np.float32))
        args = [str(small), str(r)]
    elif case == "bad_extension":
        bad = tmp_path / "x.txt"
        bad.write_text("hello")
        args = [str(bad), str(r)]
    else:
        bad = tmp_path / "broken.png"
        bad.write_bytes(b"\x89PNG not really")
        args = [str(bad), str(r)]
    assert C.main(args) == 2
    cap = capsys.readouterr()
    assert cap.out == ""
    assert len(cap.err.strip().splitlines()) == 1 and cap.err.startswith("mgl-gi compare: ")


def test_add_parser_wires_a_subcommand(tmp_path, capsys):
    t, r, _, _ = _images(tmp_path)
    parser = argparse.ArgumentParser(prog="mgl-gi")
    C.add_parser(parser.add_subparsers(dest="command"))
    args = parser.parse_args(["compare", str(t), str(r), "--json"])
    assert args.func(args) == 0
    assert "relmse" in json.loads(capsys.readouterr().out)
