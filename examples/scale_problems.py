#!/usr/bin/env python3
"""The scale problems of docs/performance.md ("Searches at 10,000 segments").

    python3 examples/scale_problems.py zigzag N [MAX_SWITCHES]   # the zig-zag of benches/search.rs, 0.9 s segments
    python3 examples/scale_problems.py tour N [MAX_SWITCHES]     # waypoint k at (1.5 k, 2 sin 0.7k, 2 + cos 0.4k)

N is the number of segments (N + 1 waypoints for the zig-zag) or of waypoints (the tour).
"""
import math
import sys


def zigzag(n, max_switches):
    out = ["format = 1", f'name = "zigzag-{n}"', "", "[timing]",
           "durations = [" + ", ".join(["0.9"] * n) + "]", ""]
    for j in range(n + 1):
        z = 0.4 if j % 2 == 1 else 0.0
        out += ["[[waypoints]]", f"position = [0.0, {0.8 * j!r}, {z!r}]", ""]
    out += ["[modes]", 'search = "branch-and-bound"', f"max_switches = {max_switches}", ""]
    for i in range(1, n):
        if i % 3 == 2:
            out += ["[[attitude]]", "axis = [0.0, 0.0, -1.0]", "half_angle_deg = 60.0",
                    f"waypoint = {i}", ""]
        elif i % 5 == 1:
            out += ["[[attitude]]", "axis = [0.0, 1.0, 0.0]", "half_angle_deg = 80.0",
                    f"waypoint = {i}", ""]
    return "\n".join(out)


def tour(k, max_switches):
    out = ["format = 1", f'name = "tour-{k}"', "", "[timing]", "nominal_speed = 2.0", ""]
    for i in range(k):
        p = [1.5 * i, 2.0 * math.sin(0.7 * i), 2.0 + math.cos(0.4 * i)]
        out += ["[[waypoints]]", "position = [" + ", ".join(repr(x) for x in p) + "]",
                "yaw = 0.0", ""]
    out += ["[modes]", 'search = "branch-and-bound"', f"max_switches = {max_switches}", ""]
    return "\n".join(out)


if __name__ == "__main__":
    kind, n = sys.argv[1], int(sys.argv[2])
    m = int(sys.argv[3]) if len(sys.argv) > 3 else 1
    print({"zigzag": zigzag, "tour": tour}[kind](n, m))
