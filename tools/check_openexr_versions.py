"""Which OpenEXR (the `openexr` Python package) versions mgl_gi's EXR code works with.

For each version given, makes a scratch virtual environment with only numpy and that
openexr, loads mgl_gi/io.py on its own (it needs nothing else of the package) and writes and
reads an EXR as mgl_gi does (float32 and half channels, alpha, string/int/float/m44f header
attributes, read back by channel, header only). Prints one line per version; exit code 0 when
every version gave the expected result (`--expect-fail` names versions that must fail).

    python tools/check_openexr_versions.py 3.2.12 3.3.0 --expect-fail 3.2.12
"""
from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import venv
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

PROBE = r"""
import importlib.util, sys, os, tempfile
import numpy as np
spec = importlib.util.spec_from_file_location("mgl_gi_io", sys.argv[1])
io = importlib.util.module_from_spec(spec); spec.loader.exec_module(io)
import OpenEXR
assert hasattr(OpenEXR, "File"), "OpenEXR.File is missing"
d = tempfile.mkdtemp()
p = os.path.join(d, "t.exr")
rgb = np.random.default_rng(0).random((6, 8, 3)).astype(np.float32)
m = np.arange(16, dtype=np.float32).reshape(4, 4)
io.write_exr(p, rgb, {"depth": rgb[..., 0], "noisy": rgb}, alpha=np.ones((6, 8)),
             attributes={"software": "probe", "mgl_gi:spp": 4, "mgl_gi:x": 1.5, "worldToCamera": m}, half=True)
back = io.read_exr(p)
h = io.read_exr_header(p)
assert np.allclose(back["beauty"], rgb, rtol=1e-3) and np.array_equal(back["depth"], rgb[..., 0])
assert h["software"] == "probe" and h["mgl_gi:spp"] == 4 and np.array_equal(h["worldToCamera"], m)
f = OpenEXR.File(p, separate_channels=True)
assert np.asarray(f.channels()["R"].pixels).dtype == np.float16
print("ok", OpenEXR.__version__ if hasattr(OpenEXR, "__version__") else "?")
"""


def probe(version: str, workdir: Path) -> tuple[bool, str]:
    env_dir = workdir / f"openexr-{version}"
    venv.EnvBuilder(with_pip=True, clear=True).create(env_dir)
    py = env_dir / "bin" / "python"
    inst = subprocess.run([str(py), "-m", "pip", "install", "-q", f"openexr=={version}", "numpy"],
                          capture_output=True, text=True)
    if inst.returncode != 0:
        return False, "pip install failed: " + (inst.stderr.strip().splitlines() or ["?"])[-1]
    script = workdir / "probe.py"
    script.write_text(PROBE)
    res = subprocess.run([str(py), str(script), str(ROOT / "mgl_gi" / "io.py")], capture_output=True, text=True)
    if res.returncode == 0:
        return True, res.stdout.strip()
    return False, (res.stderr.strip().splitlines() or ["?"])[-1]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("versions", nargs="+")
    ap.add_argument("--expect-fail", nargs="*", default=[])
    args = ap.parse_args()
    good = True
    with tempfile.TemporaryDirectory() as tmp:
        for v in args.versions:
            ok, text = probe(v, Path(tmp))
            expected = v not in args.expect_fail
            good &= ok == expected
            print(f"openexr {v}: {'works' if ok else 'fails'} ({text}){'' if ok == expected else '  <- unexpected'}")
    return 0 if good else 1


if __name__ == "__main__":
    sys.exit(main())
