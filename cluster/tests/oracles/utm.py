"""UTM oracle for the importer's projection (cluster/import/src/projection.rs).

Reads lines "zone north lon lat" on stdin and writes "easting northing" for
each, computed by pyproj (PROJ) for WGS84 UTM (EPSG:326zz / 327zz).
cluster/tests/import.rs runs it and compares, point by point.
"""
import sys

from pyproj import Transformer

transformers = {}
for line in sys.stdin:
    zone, north, lon, lat = line.split()
    code = (32600 if north == "1" else 32700) + int(zone)
    t = transformers.get(code)
    if t is None:
        t = transformers[code] = Transformer.from_crs("EPSG:4326", f"EPSG:{code}", always_xy=True)
    e, n = t.transform(float(lon), float(lat))
    print(f"{e!r} {n!r}")
