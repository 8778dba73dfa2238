"""Decode-rate benchmark of the readers (512x256 frames, as the tracker's target).

``python -m pipeline.io.bench [--frames N] [--out reports/bench]`` writes
``io.md`` and ``io.csv``: frames per second for sequential decoding
(``iter_frames``), sequential ``get_frame`` and random ``get_frame``, per
format, beside a baseline measured in the same run (the library's own bare
read loop: cv2.VideoCapture.read, tifffile page reads, pyMRAW/pims).
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np


def _frames(n: int, shape=(256, 512), bit_depth: int = 8):
    rng = np.random.default_rng(0)
    yy, xx = np.mgrid[0:shape[0], 0:shape[1]]
    vmax = (1 << bit_depth) - 1
    for k in range(n):
        base = 0.5 + 0.35 * np.sin(xx / 17.0 + 0.05 * k) * np.cos(yy / 23.0)
        noisy = base * vmax + rng.normal(0, 0.02 * vmax, shape)
        yield np.clip(np.rint(noisy), 0, vmax).astype(np.uint8 if bit_depth == 8 else np.uint16)


def _rate(fn, n: int) -> float:
    t = time.perf_counter()
    fn()
    return n / (time.perf_counter() - t)


def _baseline(path: Path, n: int) -> tuple[str, float]:
    import warnings
    suffix = path.suffix.lower()
    if suffix in (".avi", ".mp4"):
        import cv2

        def run():
            cap = cv2.VideoCapture(str(path), cv2.CAP_FFMPEG)
            while True:
                ok, img = cap.read()
                if not ok:
                    break
                cv2.cvtColor(img, cv2.COLOR_BGR2GRAY)
            cap.release()
        return "cv2 read loop + grey", _rate(run, n)
    if suffix == ".tif":
        import tifffile

        def run():
            with tifffile.TiffFile(str(path)) as tif:
                for page in tif.pages:
                    page.asarray()
        return "tifffile page loop", _rate(run, n)
    if suffix == ".mraw":
        import pyMRAW

        def run():
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                images, _ = pyMRAW.load_video(str(path.with_suffix(".cihx")))
                np.asarray(images[-1]).sum()
        return "pyMRAW load_video (all in memory)", _rate(run, n)
    if suffix == ".cine":
        import pims

        def run():
            c = pims.Cine(str(path))
            for k in range(len(c)):
                c.get_frame(k)
            c.close()
        return "pims.Cine get_frame loop", _rate(run, n)
    return "-", float("nan")


def run_benchmark(n: int = 1000, out: Path = Path("reports/bench")) -> list[dict]:
    from pipeline.io import open_recording, write_recording
    from pipeline.outputs import write_text
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        cases = [("avi", "ffv1.avi", 8, {}), ("avi", "raw.avi", 8, {"codec": "raw"}), ("avi", "mjpg.avi", 8, {"codec": "mjpg"}),
                 ("mp4", "h264.mp4", 8, {}), ("tiff", "stack.tif", 8, {}),
                 ("folder", "png/", 8, {}), ("mraw", "m8.mraw", 8, {}), ("mraw", "m12.mraw", 12, {}),
                 ("cine", "c8.cine", 8, {}), ("cine", "c12p.cine", 12, {"packed": True})]
        rng = np.random.default_rng(1)
        for fmt, name, bd, opts in cases:
            target = str(tmp / name) + ("/" if name.endswith("/") else "")
            path = write_recording(target, _frames(n, bit_depth=bd), fps=10000, bit_depth=bd, **opts)
            with open_recording(path) as rec:
                rec.get_frame(0)
                seq = _rate(lambda: [None for _ in rec.iter_frames()], n)
            with open_recording(path) as rec:
                get = _rate(lambda: [None for k in range(n) if rec.get_frame(k) is None], n)
                idx = rng.integers(0, n, 50)
                rnd = _rate(lambda: [None for k in idx if rec.get_frame(int(k)) is None], len(idx))
            base_name, base = _baseline(path, n)
            rows.append(dict(format=fmt, file=name, bit_depth=bd, frames=n, iter_fps=seq, get_frame_fps=get,
                             random_fps=rnd, baseline=base_name, baseline_fps=base))
    out.mkdir(parents=True, exist_ok=True)
    import pandas as pd
    df = pd.DataFrame(rows)
    write_text(out / "io.csv", df.to_csv(index=False))
    lines = ["# Reader decode rates (512x256 frames)", "",
             f"{n} frames per file; frames per second, decode only (no tracking). "
             "Target: decoding far faster than the tracker's 300 fps.", "",
             "| file | bits | iter_frames | get_frame (sequential) | get_frame (random) | baseline | baseline fps |",
             "|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['file']} | {r['bit_depth']} | {r['iter_fps']:.0f} | {r['get_frame_fps']:.0f} | "
                     f"{r['random_fps']:.0f} | {r['baseline']} | {r['baseline_fps']:.0f} |")
    write_text(out / "io.md", "\n".join(lines) + "\n")
    return rows


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="pipeline bench io", description=__doc__)
    p.add_argument("--frames", type=int, default=1000)
    p.add_argument("--out", type=Path, default=Path("reports/bench"))
    a = p.parse_args(argv)
    for r in run_benchmark(a.frames, a.out):
        print(f"{r['file']:>10}: iter {r['iter_fps']:8.0f} fps, get_frame {r['get_frame_fps']:8.0f}, "
              f"random {r['random_fps']:7.0f}; {r['baseline']} {r['baseline_fps']:.0f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
