#!/usr/bin/env python3
"""Pairs per grain within a gap of each other, for a 2-D LAMMPS data file of spheres.

The question it answers: how many of the neighbour list's pairs (gap below the skin) would a
thinner inner list keep? The gap is the distance minus the two radii (internal units: d).
The grains move in LAMMPS's x-y plane (saltus's x-z), periodic in x, as in the benchmark
bed. Pairs of two glued grains (`--glued-type`, LAMMPS type 2 in the bed) are left out, as
saltus's list leaves them out; every grain counts in the "per grain".

    python3 benches/list_gaps.py ../shared/bench/lammps/bed_launched.data

Standard library only. docs/performance.md, "What the missed targets would take", quotes its output.
"""

import argparse
import math
import sys


def fail(msg):
    sys.exit(f"list_gaps: {msg}")


def read_spheres(path):
    """(x, y, radius, type) of each atom of an `Atoms # sphere` section, and the x range."""
    try:
        lines = open(path).read().split("\n")
    except OSError as e:
        fail(f"cannot read {path}: {e.strerror}")
    xlo = xhi = None
    natoms = None
    for line in lines:
        f = line.split()
        if len(f) == 2 and f[1] == "atoms":
            natoms = int(f[0])
        if len(f) == 4 and f[2] == "xlo":
            xlo, xhi = float(f[0]), float(f[1])
    if natoms is None or xlo is None:
        fail(f"{path}: no atom count or x range in the header")
    start = next((k for k, l in enumerate(lines) if l.startswith("Atoms")), None)
    if start is None:
        fail(f"{path}: no Atoms section")
    if lines[start].split("#")[-1].strip() != "sphere":
        fail(f"{path}: atom style '{lines[start]}' is not 'Atoms # sphere'")
    grains = []
    for n, line in enumerate(lines[start + 2 : start + 2 + natoms]):
        # atom-ID atom-type diameter density x y z
        f = line.split()
        if len(f) < 7:
            fail(f"{path}: atom line {n + 1} of the Atoms section has {len(f)} fields, not 7")
        grains.append((float(f[4]), float(f[5]), 0.5 * float(f[2]), int(f[1])))
    if len(grains) != natoms:
        fail(f"{path}: {len(grains)} atom lines, the header says {natoms}")
    return grains, xhi - xlo


def gaps_below(grains, length, cutoff, glued_type):
    """The gaps of all pairs closer than `cutoff`, from a cell list, without glued pairs."""
    rmax = max(g[2] for g in grains)
    size = 2.0 * rmax + cutoff
    ncx = int(length // size)
    if ncx < 3:
        fail(f"periodic length {length} d is below 3 cells of {size} d: not supported")
    cells = {}
    for n, (x, y, _, _) in enumerate(grains):
        cells.setdefault((int((x % length) / length * ncx) % ncx, int(y // size)), []).append(n)
    half = 0.5 * length
    gaps = []
    for (cx, cy), items in cells.items():
        # every cell with each of its 9 neighbours (itself included); a pair of grains is
        # counted once, from its lower index
        for dx in (-1, 0, 1):
            for dy in (-1, 0, 1):
                other = cells.get(((cx + dx) % ncx, cy + dy), [])
                for a in items:
                    xa, ya, ra, ta = grains[a]
                    for b in other:
                        if b <= a:
                            continue
                        xb, yb, rb, tb = grains[b]
                        if ta == glued_type and tb == glued_type:
                            continue
                        d = xb - xa
                        if d > half:
                            d -= length
                        elif d < -half:
                            d += length
                        gap = math.hypot(d, yb - ya) - ra - rb
                        if gap < cutoff:
                            gaps.append(gap)
    return gaps


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("data", help="LAMMPS data file (atom style sphere)")
    p.add_argument(
        "--gaps",
        default="0,0.01,0.02,0.03,0.05,0.1,0.2",
        help="gaps (d) to count below, comma-separated; the largest is the list's skin",
    )
    p.add_argument(
        "--glued-type", type=int, default=2, help="LAMMPS atom type of the glued grains (2)"
    )
    a = p.parse_args()
    try:
        levels = sorted(float(g) for g in a.gaps.split(","))
    except ValueError:
        fail(f"--gaps {a.gaps!r}: expected numbers (d) separated by commas")
    if levels[0] < 0:
        fail(f"--gaps: {levels[0]} is negative; gaps are >= 0 d")
    grains, length = read_spheres(a.data)
    gaps = gaps_below(grains, length, levels[-1], a.glued_type)
    n = len(grains)
    print(f"# {n} grains, L = {length} d; pairs per grain with gap < g (g = 0: touching),")
    print(f"# pairs of two grains of type {a.glued_type} (glued) left out")
    print("gap_d,pairs_per_grain")
    for g in levels:
        print(f"{g},{sum(1 for x in gaps if x < g) / n:.4f}")


if __name__ == "__main__":
    main()
