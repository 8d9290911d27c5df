#!/usr/bin/env python3
"""Pairs per grain within a gap of each other, for a LAMMPS data file of spheres.

The question it answers: how many of the neighbour list's pairs (gap below the skin) would a
thinner inner list keep? The gap is the distance minus the two radii (internal units: d).
Periodic in x, as the benchmark bed is.

    python3 benches/list_gaps.py ../shared/bench/lammps/bed_launched.data

Standard library only. The README's "What the missed targets would take" quotes its output.
"""

import argparse
import math
import sys


def read_spheres(path):
    """(x, z, radius) of each atom of an `Atoms # sphere` section, and the x range."""
    lines = open(path).read().split("\n")
    xlo = xhi = None
    natoms = None
    for line in lines:
        f = line.split()
        if len(f) == 2 and f[1] == "atoms":
            natoms = int(f[0])
        if len(f) == 4 and f[2] == "xlo":
            xlo, xhi = float(f[0]), float(f[1])
    if natoms is None or xlo is None:
        sys.exit(f"{path}: no atom count or x range in the header")
    try:
        start = next(k for k, l in enumerate(lines) if l.startswith("Atoms")) + 2
    except StopIteration:
        sys.exit(f"{path}: no Atoms section")
    grains = []
    for line in lines[start : start + natoms]:
        # atom-ID atom-type diameter density x y z
        f = line.split()
        grains.append((float(f[4]), float(f[5]), 0.5 * float(f[2])))
    return grains, xhi - xlo


def gaps_below(grains, length, cutoff):
    """The gaps of all pairs closer than `cutoff`, from a cell list."""
    rmax = max(r for _, _, r in grains)
    size = 2.0 * rmax + cutoff
    ncx = int(length // size)
    if ncx < 3:
        sys.exit(f"periodic length {length} d is below 3 cells of {size} d: not supported")
    cells = {}
    for n, (x, z, _) in enumerate(grains):
        cells.setdefault((int((x % length) / length * ncx) % ncx, int(z // size)), []).append(n)
    half = 0.5 * length
    gaps = []
    for (cx, cz), items in cells.items():
        # each unordered pair of cells once (a cell with itself included)
        for dx in (-1, 0, 1):
            for dz in (-1, 0, 1):
                other = cells.get(((cx + dx) % ncx, cz + dz), [])
                for a in items:
                    xa, za, ra = grains[a]
                    for b in other:
                        if b <= a:
                            continue
                        xb, zb, rb = grains[b]
                        d = xb - xa
                        if d > half:
                            d -= length
                        elif d < -half:
                            d += length
                        gap = math.hypot(d, zb - za) - ra - rb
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
    a = p.parse_args()
    levels = sorted(float(g) for g in a.gaps.split(","))
    grains, length = read_spheres(a.data)
    gaps = gaps_below(grains, length, levels[-1])
    n = len(grains)
    print(f"# {n} grains, L = {length} d; pairs per grain with gap < g (g = 0: touching)")
    print("gap_d,pairs_per_grain")
    for g in levels:
        print(f"{g},{sum(1 for x in gaps if x < g) / n:.4f}")


if __name__ == "__main__":
    main()
