#!/usr/bin/env python3
"""Oracle test: `trompe sun` against pvlib's NREL SPA.

Draws random UTC times (1950-2100), latitudes (-89..89) and longitudes,
asks pvlib.solarposition.get_solarposition (method nrel_numpy) and
`trompe sun --batch --json` for the sun at each, with the same delta T
(pvlib's spa.calculate_deltat for the date: the test is of the algorithm,
not of two delta T extrapolations), height 0 m, 1013.25 hPa and 12 C, and
asserts that azimuth, geometric elevation and apparent (refracted)
elevation all agree within 0.01 degree.

    .venv/bin/python cluster/tests/oracles/sun_pvlib.py --bin target/release/trompe
"""
import argparse
import json
import subprocess
import sys
from datetime import datetime, timedelta, timezone

import numpy as np
import pandas as pd
import pvlib

TOLERANCE_DEG = 0.01


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--bin", default="target/release/trompe", help="the trompe binary")
    ap.add_argument("--samples", type=int, default=400)
    ap.add_argument("--seed", type=int, default=20250621)
    args = ap.parse_args()

    rng = np.random.default_rng(args.seed)
    start = datetime(1950, 1, 1, tzinfo=timezone.utc)
    span = (datetime(2101, 1, 1, tzinfo=timezone.utc) - start).total_seconds()
    times = [start + timedelta(seconds=int(s)) for s in rng.uniform(0, span, args.samples)]
    lats = rng.uniform(-89.0, 89.0, args.samples)
    lons = rng.uniform(-180.0, 180.0, args.samples)
    deltas = [float(pvlib.spa.calculate_deltat(t.year, t.month)) for t in times]

    lines = "".join(
        f"{t.strftime('%Y-%m-%dT%H:%M:%SZ')} {float(lat)!r} {float(lon)!r} {float(dt)!r}\n" for t, lat, lon, dt in zip(times, lats, lons, deltas)
    )
    run = subprocess.run(
        [args.bin, "sun", "--batch", "--json", "--pressure", "1013.25", "--temperature", "12", "--height", "0"],
        input=lines,
        capture_output=True,
        text=True,
        check=False,
    )
    if run.returncode != 0:
        print(run.stderr, file=sys.stderr)
        print(f"FAIL: {args.bin} sun exited {run.returncode}")
        return 1
    ours = [json.loads(l) for l in run.stdout.splitlines() if l.strip()]
    if len(ours) != args.samples:
        print(f"FAIL: {len(ours)} answers for {args.samples} questions")
        return 1

    err = {"azimuth": [], "geometric elevation": [], "apparent elevation": []}
    worst = {k: (0.0, None) for k in err}
    raw_az = []
    for t, lat, lon, dt, o in zip(times, lats, lons, deltas, ours):
        ref = pvlib.solarposition.get_solarposition(
            pd.DatetimeIndex([t]), lat, lon, altitude=0.0, pressure=101325.0, method="nrel_numpy", temperature=12.0, delta_t=dt
        ).iloc[0]
        daz = (o["azimuth_deg"] - ref["azimuth"] + 180.0) % 360.0 - 180.0
        # Azimuth is ill-defined at the zenith: the assertion is on the raw
        # difference; its product with the cosine of the elevation (how far
        # it moves the sun on the sky) is printed too.
        raw_az.append(abs(daz))
        daz *= np.cos(np.radians(ref["elevation"]))
        e = {
            "azimuth": abs(daz),
            "geometric elevation": abs(o["geometric_elevation_deg"] - ref["elevation"]),
            "apparent elevation": abs(o["elevation_deg"] - ref["apparent_elevation"]),
        }
        for k, v in e.items():
            err[k].append(v)
            if v > worst[k][0]:
                worst[k] = (v, f"{t.isoformat()} lat {lat:.4f} lon {lon:.4f}")

    ok = True
    print(f"trompe sun vs pvlib {pvlib.__version__} NREL SPA, {args.samples} random times 1950-2100, latitudes -89..89:")
    raw_az = np.asarray(raw_az)
    print(f"  {'azimuth':20s} max {raw_az.max():.2e} deg, mean {raw_az.mean():.2e} deg")
    ok &= bool(raw_az.max() < TOLERANCE_DEG)
    for k, v in err.items():
        v = np.asarray(v)
        name = "azimuth x cos(elev)" if k == "azimuth" else k
        print(f"  {name:20s} max {v.max():.2e} deg, mean {v.mean():.2e} deg (worst at {worst[k][1]})")
        ok &= bool(v.max() < TOLERANCE_DEG)
    passed = 1 if ok else 0
    print(f"{passed} passed, {1 - passed} failed")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
