"""A coastal test sea from a real nearshore model: irregular oblique swell shoaling over a barred beach (ANUGA).

The project's own sample shares the add-on's assumptions; this one does not. ANUGA (Geoscience Australia's
finite-volume shallow-water solver, with wetting and drying) computes the water; this script only sets up
the beach, sends a JONSWAP sea in at the offshore side and samples the water surface on a regular grid.

    pip install anuga==4.1.0      # builds from source with a C compiler (meson-python, cython, numpy)
    python tools/coastal_anuga.py tests/corpus/coastal_anuga.npz

Settings (all in the output's ``settings`` string too):

- grid 144 rows x 176 columns of 1.5 m (216 m alongshore x 264 m cross-shore), one triangle-cross per cell;
- bed: 6 m deep at the offshore side (column 0), a plane beach rising to +1.2 m at the shore side, a 1 m
  bar 0.55 of the way in whose crest dips every 108 m alongshore (rip channels); Manning n = 0.025;
- swell: JONSWAP (Hs 1.0 m, Tp 7 s, gamma 3.3), 48 components from 0.6 to 2.5 fp, mean direction 15 deg
  from shore-normal with +-10 deg spread, random phases (seed 7), linear long-wave momentum at the inlet,
  ramped in over 10 s; the alongshore sides and the beach are walls;
- output: 48 frames at 2 frames per second after 70 s of spin-up. ``heights`` is the water surface (m above
  still water), ``land`` the dry cells (depth < 5 cm); dry cells are stored at height 0, as a plateau.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

ROWS, COLS, CELL = 144, 176, 1.5
FRAMES, FPS, SPINUP = 48, 2.0, 70.0
HS, TP, GAMMA, DIRECTION, SPREAD, COMPONENTS, SEED = 1.0, 7.0, 3.3, 15.0, 10.0, 48, 7
DEPTH, SHORE_TOP, BAR, MANNING, DRY = 6.0, 1.2, 1.0, 0.025, 0.05
G = 9.81


def bed(x, y):
    """Bed elevation (m, still water at 0) at cross-shore ``x`` and alongshore ``y``."""
    length, width = COLS * CELL, ROWS * CELL
    plane = -DEPTH + (DEPTH + SHORE_TOP) * (x / length) ** 1.3
    rip = 0.5 + 0.5 * np.cos(2 * np.pi * y / (width / 2))
    bar = BAR * (0.35 + 0.65 * rip) * np.exp(-(((x - 0.55 * length) / 14.0) ** 2))
    return plane + bar


def jonswap_components():
    """Amplitudes, angular frequencies, directions and phases of the incoming sea."""
    rng = np.random.default_rng(SEED)
    fp = 1.0 / TP
    f = np.linspace(0.6 * fp, 2.5 * fp, COMPONENTS)
    df = f[1] - f[0]
    sigma = np.where(f <= fp, 0.07, 0.09)
    shape = np.exp(-1.25 * (fp / f) ** 4) * f**-5 * GAMMA ** np.exp(-((f - fp) ** 2) / (2 * sigma**2 * fp**2))
    amp = np.sqrt(2 * shape * df)
    amp *= HS / (4 * np.sqrt(np.sum(amp**2) / 2))  # Hs = 4 sqrt(m0)
    theta = np.radians(DIRECTION + rng.uniform(-SPREAD, SPREAD, COMPONENTS))
    phase = rng.uniform(0, 2 * np.pi, COMPONENTS)
    return amp, 2 * np.pi * f, theta, phase


def make_inlet(amp, omega, theta, phase):
    c0 = np.sqrt(G * DEPTH)
    ky = omega / c0 * np.sin(theta)

    def inlet(t, x, y):
        ramp = min(t / 10.0, 1.0)
        waves = amp * np.cos(ky * y - omega * t + phase)
        eta = ramp * waves.sum()
        return [eta, ramp * c0 * np.sum(waves * np.cos(theta)), ramp * c0 * np.sum(waves * np.sin(theta))]

    return inlet


def run(out: Path) -> None:
    import anuga

    t0 = time.time()
    domain = anuga.rectangular_cross_domain(COLS, ROWS, len1=COLS * CELL, len2=ROWS * CELL)
    domain.set_name("coastal_anuga")
    domain.set_datadir(str(out.parent))
    domain.set_store(False)
    domain.set_quantity("elevation", lambda x, y: bed(x, y), location="centroids")
    domain.set_quantity("friction", MANNING)
    domain.set_quantity("stage", lambda x, y: np.maximum(bed(x, y), 0.0), location="centroids")
    inlet = anuga.Time_space_boundary(domain, function=make_inlet(*jonswap_components()))
    wall = anuga.Reflective_boundary(domain)
    domain.set_boundary({"left": inlet, "right": wall, "top": wall, "bottom": wall})

    # rectangular_cross numbers the rectangles column by column (x-major), four triangles each
    heights = np.zeros((FRAMES, ROWS, COLS), np.float32)
    land = np.zeros((FRAMES, ROWS, COLS), bool)
    elev = domain.quantities["elevation"].centroid_values.reshape(COLS, ROWS, 4).mean(axis=2).T
    frame = 0
    for t in domain.evolve(yieldstep=1.0 / FPS, finaltime=SPINUP + (FRAMES - 1) / FPS):
        if t < SPINUP - 1e-6:
            continue
        stage = domain.quantities["stage"].centroid_values.reshape(COLS, ROWS, 4).mean(axis=2).T
        dry = stage - elev < DRY
        heights[frame] = np.where(dry, 0.0, stage)
        land[frame] = dry
        frame += 1
        print(f"frame {frame}/{FRAMES} at t = {t:.1f} s ({time.time() - t0:.0f} s)", flush=True)
    settings = __doc__.split("Settings")[1].strip()
    np.savez_compressed(out, heights=heights, land=land, cell_size=np.float32(CELL), fps=np.float32(FPS),
                        bed=elev.astype(np.float32), settings=np.array(settings))
    print(f"wrote {out}: {FRAMES} frames {ROWS}x{COLS}, dry {land.mean():.1%}, {time.time() - t0:.0f} s")


if __name__ == "__main__":
    run(Path(sys.argv[1] if len(sys.argv) > 1 else "tests/corpus/coastal_anuga.npz"))
