"""Frames per second of the measured-vesicle analysis (``harmonicvesicle analyse``) on 512 x 512 frames.

    python benchmarks/analysis_speed.py [--frames 300] [--size 512] [--pixel-size 0.1] [--noise 0.02]
                                        [--repeat 3] [--workers 1] [--out FILE.md]

A stack of phase-contrast-like frames (harmonicvesicle.plots.render: a vesicle of 10 um radius with a turning
elliptical and triangular deformation, halo, blur, uneven illumination, pixel noise) is written as a
multi-page TIFF; then the analysis is timed as the command runs it (``--workers`` processes share the detection):

* ``detect``: reading the frames and finding the contour of every frame (analyse_frames: flat field,
  candidates, sub-pixel contour, refinement, radius about the centroid);
* ``observe + analyse + write``: the project's observers (contour_observables), the run's analysis
  (regime, spectra, periods, noise floor) and the atomic netCDF file (write_measured).

fps = frames / (detect + observe + analyse + write), the best of ``--repeat`` runs (the machine is shared:
the best is the least disturbed). The numbers and the machine's load are written to ``--out``.
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from harmonicvesicle.measured import analyse_frames, open_frames, write_measured  # noqa: E402
from harmonicvesicle.plots.render import RenderSettings, render_contours, write_stack  # noqa: E402


def make_stack(path, n, size, pixel, noise):
    st = RenderSettings(size_px=size, pixel_size_um=pixel, noise=noise, seed=1)
    phi = 2 * np.pi * np.arange(512) / 512
    rng = np.random.default_rng(2)
    frames = np.empty((n, size, size), dtype=np.uint16)
    for k in range(n):
        a = 0.02 * k
        r = 10.0 + 1.5 * np.cos(2 * (phi - a)) + 0.3 * np.cos(3 * (phi + a)) + 0.1 * np.cos(5 * phi)
        frames[k] = render_contours(r, st, rng=rng)
    write_stack(frames, path, pixel_size_um=pixel, frame_interval_s=0.05)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--frames", type=int, default=300)
    ap.add_argument("--size", type=int, default=512)
    ap.add_argument("--pixel-size", type=float, default=0.1)
    ap.add_argument("--noise", type=float, default=0.02)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--workers", type=int, default=1, help="processes sharing the frames (analyse --workers)")
    ap.add_argument("--out", default=None, help="write the results (markdown) here")
    a = ap.parse_args(argv)
    with tempfile.TemporaryDirectory() as d:
        tif = Path(d) / "frames.tif"
        t0 = time.perf_counter()
        make_stack(tif, a.frames, a.size, a.pixel_size, a.noise)
        t_make = time.perf_counter() - t0
        # warm-up: imports and the observer's compiled kernel (cached by numba)
        write_measured(analyse_frames(open_frames(tif)), Path(d) / "warm.nc", overwrite=True)
        runs = []
        for _ in range(a.repeat):
            t0 = time.perf_counter()
            rec = analyse_frames(open_frames(tif), workers=a.workers)
            t1 = time.perf_counter()
            write_measured(rec, Path(d) / "m.nc", overwrite=True)
            t2 = time.perf_counter()
            runs.append((t1 - t0, t2 - t1, int(rec.missing.sum())))
    best = min(runs, key=lambda r: r[0] + r[1])
    det, rest, miss = best
    fps = a.frames / (det + rest)
    load = os.getloadavg()
    lines = [
        "# Analysis speed of `harmonicvesicle analyse`", "",
        f"Command: `python benchmarks/analysis_speed.py --frames {a.frames} --size {a.size} --pixel-size "
        f"{a.pixel_size:g} --noise {a.noise:g} --repeat {a.repeat} --workers {a.workers}`", "",
        f"Machine: {platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}; load average "
        f"at the end {load[0]:.2f} / {load[1]:.2f} / {load[2]:.2f} (1 / 5 / 15 min; the machine is shared)", "",
        f"Frames: {a.frames} of {a.size} x {a.size} pixels (uint16 TIFF), a 10 um vesicle at {a.pixel_size:g} um "
        f"per pixel, noise {a.noise:g}; {miss} frame(s) without a contour.", "",
        "| stage | s (best of %d) | ms per frame |" % a.repeat,
        "|---|---:|---:|",
        f"| read + detect contours + radius about the centroid | {det:.3f} | {1e3 * det / a.frames:.2f} |",
        f"| observers + run analysis + netCDF file | {rest:.3f} | {1e3 * rest / a.frames:.2f} |",
        f"| total | {det + rest:.3f} | {1e3 * (det + rest) / a.frames:.2f} |", "",
        f"**{fps:.0f} frames per second** with {a.workers} process(es) (target: at least 60 on 2 cores).", "",
        "All runs (detect s, rest s): " + ", ".join(f"({r[0]:.3f}, {r[1]:.3f})" for r in runs)
        + f"; making the stack took {t_make:.1f} s.",
    ]
    text = "\n".join(lines) + "\n"
    print(text, end="")
    if a.out:
        Path(a.out).write_text(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
