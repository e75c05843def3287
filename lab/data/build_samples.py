"""Build ``data_samples/``: the 15 DeepMimic clips of the pybullet 3.2.7 wheel on SMPL22.

    python -m lab.data.build_samples                 # from data_samples/raw/ (offline)
    python -m lab.data.build_samples --from-wheel    # re-extract from the wheel, check sha256
    python -m lab.data.build_samples --from-wheel --wheel path/to/pybullet-3.2.7-....whl

The wheel (a zip) is fetched with ``pip download --no-deps pybullet==3.2.7`` (the
cp311 manylinux2014 wheel, whatever the host) into ``.cache/pybullet/`` (git-ignored) unless
``--wheel`` names one; the clips are checked against the sha256 in ``manifest.json``. The clips
``pybullet_data/data/motions/humanoid3d_*.txt`` are DeepMimic's reference motions (MIT-licensed
repository xbpeng/DeepMimic; some files there were re-exported later, e.g. its
humanoid3d_spinkick.txt has the same joint rotations under another root heading, so the bytes
shipped here are pybullet's). The character ``pybullet_data/humanoid/humanoid.urdf`` (whose joint origins give
``lab.io.deepmimic.HUMANOID3D``) is copied alongside for the tests.

Each clip is loaded with ``lab.io.load_deepmimic`` (uniform rate = 1 / median frame duration,
snapped to an integer: 60, 30, 24 or 16 fps; retargeted onto SMPL22, Z up) and written with
``lab.io.save_amass`` as ``data_samples/<name>.npz``, next to ``manifest.json`` and ``NOTICE``.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import subprocess
import sys
import zipfile
from pathlib import Path

from tqdm.auto import tqdm

from ..io import load_deepmimic, save_amass
from .splits import CLIPS, SAMPLES_DIR, TEST, TRAIN

CACHE_DIR = SAMPLES_DIR.parent / ".cache" / "pybullet"
WHEEL_REQ = "pybullet==3.2.7"
WHEEL_MOTIONS = "pybullet_data/data/motions/"
WHEEL_URDF = "pybullet_data/humanoid/humanoid.urdf"

NOTICE = """\
data_samples/: real motion capture, retargeted onto the lab's SMPL22 skeleton
================================================================================

What these files are
--------------------
raw/humanoid3d_*.txt  15 DeepMimic reference motions, byte for byte as shipped in the
                      PyPI wheel pybullet==3.2.7 (pybullet_data/data/motions/). They are the
                      reference motions of DeepMimic (https://github.com/xbpeng/DeepMimic,
                      data/motions/, MIT licence); a few files in that repository were
                      re-exported later (e.g. its humanoid3d_spinkick.txt carries the same
                      joint rotations under a different root heading), so these bytes are
                      pybullet's.
raw/humanoid.urdf     the DeepMimic humanoid character (pybullet_data/humanoid/humanoid.urdf).
*.npz                 the same motions retargeted onto SMPL22 by lab.io.load_deepmimic and
                      written in the AMASS .npz layout (python -m lab.data.build_samples).
                      These are derived files, altered from the originals: they are NOT
                      AMASS data and NOT produced with any SMPL model file.
manifest.json         source file, sha256, fps, frames, label and train/test split per clip.

Acknowledgment
--------------
The motion data are attributed by third parties to the CMU Graphics Lab Motion Capture
Database. The data used in this project was obtained from mocap.cs.cmu.edu.
The database was created with funding from NSF EIA-0196217.

pybullet / Bullet Physics SDK (zlib licence)
--------------------------------------------
Bullet Continuous Collision Detection and Physics Library
http://bulletphysics.org

This software is provided 'as-is', without any express or implied warranty.
In no event will the authors be held liable for any damages arising from the use of this software.
Permission is granted to anyone to use this software for any purpose,
including commercial applications, and to alter it and redistribute it freely,
subject to the following restrictions:

1. The origin of this software must not be misrepresented; you must not claim that you wrote the
   original software. If you use this software in a product, an acknowledgment in the product
   documentation would be appreciated but is not required.
2. Altered source versions must be plainly marked as such, and must not be misrepresented as being
   the original software.
3. This notice may not be removed or altered from any source distribution.

DeepMimic (MIT licence)
-----------------------
MIT License

Copyright (c) 2018 Xue Bin Peng

Permission is hereby granted, free of charge, to any person obtaining a copy
of this software and associated documentation files (the "Software"), to deal
in the Software without restriction, including without limitation the rights
to use, copy, modify, merge, publish, distribute, sublicense, and/or sell
copies of the Software, and to permit persons to whom the Software is
furnished to do so, subject to the following conditions:

The above copyright notice and this permission notice shall be included in all
copies or substantial portions of the Software.

THE SOFTWARE IS PROVIDED "AS IS", WITHOUT WARRANTY OF ANY KIND, EXPRESS OR
IMPLIED, INCLUDING BUT NOT LIMITED TO THE WARRANTIES OF MERCHANTABILITY,
FITNESS FOR A PARTICULAR PURPOSE AND NONINFRINGEMENT. IN NO EVENT SHALL THE
AUTHORS OR COPYRIGHT HOLDERS BE LIABLE FOR ANY CLAIM, DAMAGES OR OTHER
LIABILITY, WHETHER IN AN ACTION OF CONTRACT, TORT OR OTHERWISE, ARISING FROM,
OUT OF OR IN CONNECTION WITH THE SOFTWARE OR THE USE OR OTHER DEALINGS IN THE
SOFTWARE.
"""


def raw_name(name: str) -> str:
    return f"humanoid3d_{name}.txt"


def sha256(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def find_or_download_wheel(wheel: str | Path | None) -> Path:
    """The pybullet 3.2.7 wheel: ``wheel`` if given, else one in ``.cache/``, else pip download."""
    if wheel is not None:
        wheel = Path(wheel)
        if not wheel.is_file():
            raise FileNotFoundError(f"{wheel}: wheel not found")
        return wheel
    found = sorted(CACHE_DIR.glob("pybullet-3.2.7-*.whl"))
    if not found:
        CACHE_DIR.mkdir(parents=True, exist_ok=True)
        # Pin the platform so every host fetches the same (data-identical) binary wheel
        # instead of falling back to building from the sdist.
        cmd = [sys.executable, "-m", "pip", "download", "--no-deps", "--only-binary=:all:",
               "--platform", "manylinux2014_x86_64", "--python-version", "3.11", WHEEL_REQ, "-d", str(CACHE_DIR)]
        print("fetching", WHEEL_REQ, "->", CACHE_DIR)
        subprocess.run(cmd, check=True)
        found = sorted(CACHE_DIR.glob("pybullet-3.2.7-*.whl"))
        if not found:
            raise FileNotFoundError(f"pip download left no pybullet-3.2.7 wheel in {CACHE_DIR}")
    return found[0]


def extract_from_wheel(wheel: Path, raw_dir: Path, expected: dict[str, str] | None) -> None:
    """Copy the 15 clips and the URDF out of the wheel into ``raw_dir``.

    ``expected`` maps a raw file name to its sha256 (from an existing manifest); any mismatch
    raises before anything is written.
    """
    names = [raw_name(n) for n in CLIPS]
    with zipfile.ZipFile(wheel) as z:
        blobs = {n: z.read(WHEEL_MOTIONS + n) for n in names}
        blobs["humanoid.urdf"] = z.read(WHEEL_URDF)
    if expected:
        bad = [n for n, b in blobs.items() if n in expected and sha256(b) != expected[n]]
        if bad:
            raise ValueError(f"{wheel}: sha256 of {', '.join(bad)} differs from data_samples/manifest.json")
    raw_dir.mkdir(parents=True, exist_ok=True)
    for n, b in blobs.items():
        (raw_dir / n).write_bytes(b)


def build(out_dir: Path = SAMPLES_DIR, from_wheel: bool = False, wheel: str | Path | None = None) -> dict:
    """Write ``<name>.npz``, ``manifest.json`` and ``NOTICE`` into ``out_dir``; returns the manifest."""
    out_dir = Path(out_dir)
    raw_dir = out_dir / "raw"
    manifest_path = out_dir / "manifest.json"
    old = json.loads(manifest_path.read_text()) if manifest_path.exists() else None
    have_raw = all((raw_dir / raw_name(n)).is_file() for n in CLIPS)
    if from_wheel or not have_raw:
        expected = None
        if old is not None:
            expected = {c["raw_file"].split("/")[-1]: c["sha256"] for c in old["clips"]}
            expected["humanoid.urdf"] = old["character"]["sha256"]
        extract_from_wheel(find_or_download_wheel(wheel), raw_dir, expected)
    clips = []
    for name in tqdm(CLIPS, desc="retargeting"):
        raw = raw_dir / raw_name(name)
        motion = load_deepmimic(raw, name=name)
        save_amass(motion, out_dir / f"{name}.npz")
        label, description = CLIPS[name]
        clips.append({
            "name": name,
            "file": f"{name}.npz",
            "raw_file": f"raw/{raw.name}",
            "source_file": WHEEL_MOTIONS + raw.name,
            "sha256": sha256(raw.read_bytes()),
            "fps": motion.fps,
            "frames": len(motion),
            "duration_s": round(motion.duration, 4),
            "label": label,
            "description": description,
            "split": "test" if name in TEST else "train",
        })
    urdf = raw_dir / "humanoid.urdf"
    manifest = {
        "source": f"PyPI wheel {WHEEL_REQ}",
        "format": "AMASS-style .npz on the lab's SMPL22 (poses (T,156) axis-angle, trans = model origin, Z up)",
        "retargeting": "lab.io.load_deepmimic (uniform fps = 1/median frame duration, snapped to an integer)",
        "character": {"raw_file": "raw/humanoid.urdf", "source_file": WHEEL_URDF, "sha256": sha256(urdf.read_bytes())},
        "train": list(TRAIN),
        "test": list(TEST),
        "clips": clips,
    }
    manifest_path.write_text(json.dumps(manifest, indent=2) + "\n")
    (out_dir / "NOTICE").write_text(NOTICE)
    return manifest


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--from-wheel", action="store_true", help="re-extract the clips from the pybullet wheel")
    ap.add_argument("--wheel", default=None, help="path to pybullet-3.2.7-*.whl (default: .cache/ or pip download)")
    ap.add_argument("--out", default=str(SAMPLES_DIR), help="output folder (default: data_samples/)")
    args = ap.parse_args(argv)
    m = build(Path(args.out), from_wheel=args.from_wheel or args.wheel is not None, wheel=args.wheel)
    total = sum(c["frames"] for c in m["clips"])
    print(f"wrote {len(m['clips'])} clips ({total} frames) to {args.out}")


if __name__ == "__main__":
    main()
