#!/usr/bin/env python3
"""Writes the 2-D blade of the validation (docs/validation.md#2-d-blade) as an ASCII STL.

A flat blade of rake angle alpha (its face against the horizontal, measured in the soil ahead):
a prism whose cross-section in the plane of travel (x forward, z up) is a parallelogram with
horizontal bottom and top, the tip (front-bottom edge) at x = 0, z = 0, the face rising
`height_mm` above the tip, the back face `thickness_mm` behind the face (measured along x); it
spans y = -half_width_mm ... +half_width_mm. Outward-oriented, closed: 12 triangles.
The validation's blades rise 50 mm above the soil surface (height = depth + 50 mm), so that the
soil they lift spills over their top instead of heaping without end.
Usage: blade_stl.py RAKE_DEG HEIGHT_MM OUT.stl [thickness_mm 20] [half_width_mm 110]
"""
import math
import sys


def blade(rake_deg, height, thickness, half):
    back = height / math.tan(math.radians(rake_deg))
    # cross-section, counter-clockwise seen from +y looking along -y (x right, z up):
    # tip, top of face, top of back, bottom of back
    xz = [(0.0, 0.0), (-back, height), (-back - thickness, height), (-thickness, 0.0)]
    # seen from +y with x right and z up the order above is clockwise; reverse for the +y cap
    lo = [(x, -half, z) for x, z in xz]
    hi = [(x, half, z) for x, z in xz]
    tris = []
    # caps: +y face outward normal +y, -y face outward normal -y
    tris += [(hi[0], hi[2], hi[1]), (hi[0], hi[3], hi[2])]
    tris += [(lo[0], lo[1], lo[2]), (lo[0], lo[2], lo[3])]
    for i in range(4):
        j = (i + 1) % 4
        tris += [(lo[i], hi[i], hi[j]), (lo[i], hi[j], lo[j])]
    return tris


def normal(a, b, c):
    u = [b[k] - a[k] for k in range(3)]
    v = [c[k] - a[k] for k in range(3)]
    n = [u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2], u[0] * v[1] - u[1] * v[0]]
    m = math.sqrt(sum(x * x for x in n))
    return [x / m for x in n]


def main():
    rake = float(sys.argv[1])
    height = float(sys.argv[2])
    out = sys.argv[3]
    thickness = float(sys.argv[4]) if len(sys.argv) > 4 else 20.0
    half = float(sys.argv[5]) if len(sys.argv) > 5 else 110.0
    tris = blade(rake, height, thickness, half)
    with open(out, "w") as f:
        f.write(f"solid blade_rake_{rake:g}\n")
        for a, b, c in tris:
            n = normal(a, b, c)
            f.write(f"  facet normal {n[0]:.6e} {n[1]:.6e} {n[2]:.6e}\n    outer loop\n")
            for p in (a, b, c):
                f.write(f"      vertex {p[0]:.6f} {p[1]:.6f} {p[2]:.6f}\n")
            f.write("    endloop\n  endfacet\n")
        f.write(f"endsolid blade_rake_{rake:g}\n")


if __name__ == "__main__":
    main()
