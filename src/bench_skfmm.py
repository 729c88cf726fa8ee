"""scikit-fmm side of `sgnav bench --compare-skfmm` (embedded in the binary, run with the
interpreter given by --skfmm-python).

Reads a JSON request on stdin: {"mask": path of a row-major u8 file (1 = traversable),
"width", "height", "source": [x, y], "dx": cell size in metres, "iterations", "orders",
"out": path prefix}. For each order it times `skfmm.distance` on the masked array the way
planners built on it call it (phi = -1 on the source cell, +1 elsewhere, blocked cells
masked), writes the last field as little-endian f32 to "<out>.<order>" (NaN where masked or
unreached) and prints one JSON object with the times and versions on stdout.
"""

import json
import sys
import time

import numpy as np
import skfmm


def main() -> None:
    req = json.load(sys.stdin)
    w, h = int(req["width"]), int(req["height"])
    traversable = np.fromfile(req["mask"], dtype=np.uint8).reshape(h, w) != 0
    sx, sy = req["source"]
    phi = np.ones((h, w), dtype=np.float64)
    phi[sy, sx] = -1.0
    phi = np.ma.MaskedArray(phi, ~traversable)
    # The source may be blocked in the mask (the planner seeds it anyway): unmask it.
    phi.mask[sy, sx] = False
    result = {"skfmm_version": skfmm.__version__, "numpy_version": np.__version__, "orders": {}}
    for order in req["orders"]:
        times_ms = []
        field = None
        for _ in range(int(req["iterations"])):
            t0 = time.perf_counter()
            field = skfmm.distance(phi, dx=float(req["dx"]), order=int(order))
            times_ms.append((time.perf_counter() - t0) * 1e3)
        filled = np.ma.filled(np.ma.MaskedArray(field, np.ma.getmaskarray(field)), np.nan)
        filled.astype("<f4").tofile(f"{req['out']}.{order}")
        result["orders"][str(order)] = times_ms
    json.dump(result, sys.stdout)


if __name__ == "__main__":
    main()
