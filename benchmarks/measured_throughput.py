"""Throughput of ``harmonicvesicle analyse`` on a 512 x 512 stack, one worker: frames per second.

    python benchmarks/measured_throughput.py [--frames 200] [--repeat 3]

A stack of phase-contrast-like frames (harmonicvesicle.plots.render: a vesicle of 10 um radius, 0.1 um
pixels, a turning elliptical deformation, halo, blur, uneven illumination, pixel noise 0.02) is written as an
ImageJ TIFF, then the whole command's pipeline (:func:`harmonicvesicle.measured.analyse_input`: reading,
detection, tracking and quality flags, observers, analysis, the file) is timed with one worker. Prints the
best of ``--repeat`` runs (the machine may be shared: the best is the least disturbed) and all of them.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from harmonicvesicle.measured import analyse_input
from harmonicvesicle.plots.render import RenderSettings, render_contours, write_stack


def make_stack(path, n: int, size: int = 512, pixel: float = 0.1):
    """n frames of a 10 um vesicle whose elliptical deformation turns by 0.02 rad per frame."""
    st = RenderSettings(size_px=size, pixel_size_um=pixel, noise=0.02, seed=1)
    phi = 2 * np.pi * np.arange(512) / 512
    rng = np.random.default_rng(2)
    frames = np.empty((n, size, size), dtype=np.uint16)
    for k in range(n):
        r = 10.0 + 1.5 * np.cos(2 * (phi - 0.02 * k)) + 0.2 * np.cos(3 * phi)
        frames[k] = render_contours(r, st, rng=rng)
    return write_stack(frames, path, pixel_size_um=pixel, frame_interval_s=0.1)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=200)
    ap.add_argument("--repeat", type=int, default=3)
    a = ap.parse_args(argv)
    with tempfile.TemporaryDirectory() as d:
        tif = make_stack(Path(d) / "stack.tif", a.frames)
        fps = []
        for k in range(a.repeat):
            t0 = time.perf_counter()
            analyse_input(tif, Path(d) / f"m{k}.nc", workers=1)
            fps.append(a.frames / (time.perf_counter() - t0))
    print(f"analyse, 512 x 512, one worker: {max(fps):.1f} frames per second (best of {a.repeat}: "
          + ", ".join(f"{f:.1f}" for f in fps) + ")")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
