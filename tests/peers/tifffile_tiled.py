"""Write a tiled, deflate-compressed GeoTIFF with tifffile (an independent TIFF writer).

Usage: tifffile_tiled.py SPEC.json
SPEC: {"raw": path of little-endian posts, row-major, "dtype": numpy dtype, "rows", "cols",
       "tile": [length, width], "predictor": bool, "scale": [3], "tie": [6], "keys": [u16...],
       "nodata": str or null, "out": path}
Prints the tile shape, compression and predictor tifffile reports for the written file.
"""
import json
import sys

import numpy as np
import tifffile

spec = json.load(open(sys.argv[1]))
a = np.fromfile(spec["raw"], dtype=spec["dtype"]).reshape(spec["rows"], spec["cols"])
extratags = [
    (33550, "d", 3, tuple(spec["scale"]), True),  # ModelPixelScaleTag
    (33922, "d", 6, tuple(spec["tie"]), True),  # ModelTiepointTag
    (34735, "H", len(spec["keys"]), tuple(spec["keys"]), True),  # GeoKeyDirectoryTag
]
if spec.get("nodata") is not None:
    extratags.append((42113, "s", 0, spec["nodata"], True))  # GDAL_NODATA
tifffile.imwrite(
    spec["out"],
    a,
    tile=tuple(spec["tile"]),
    compression="zlib",
    predictor=bool(spec["predictor"]),
    photometric="minisblack",
    extratags=extratags,
)
with tifffile.TiffFile(spec["out"]) as t:
    p = t.pages[0]
    assert p.is_tiled, "tifffile wrote strips"
    back = p.asarray()
    assert back.shape == a.shape and np.array_equal(back, a, equal_nan=True), "tifffile round trip"
    print(p.tile, p.compression.name, getattr(p.predictor, "name", p.predictor))
