"""Argoverse 1 drivable-area rasters, read as argoverse-api's `ArgoverseMap` reads them.

Per city, in the map folder (or its `map_files/`, the official layout):
  `{CITY}_{ID}_driveable_area_mat_2019_05_28.npy`  (H, W) uint8, 1 = drivable, 1 m per pixel;
  `{CITY}_{ID}_npyimage_to_city_se2_2019_05_28.npy`  (3, 3) SE(2) matrix;
  `pruned_argoverse_{CITY}_{ID}_vector_map.xml`  lane centre lines (optional here).
The official ids are PIT 10314 and MIA 10316 (argoverse-api `PITTSBURGH_ID`, `MIAMI_ID`); any id is
accepted, the files are found by name.

The transform, despite its file name, maps *city* points to *image* points (argoverse-api names it
`npyimage_T_city`): `get_raster_layer_points_boolean` applies it as is to the city points and
inverts it only to draw image contours in the city frame. Its query rule, reproduced exactly:

    ij = trunc(M @ [round(x), round(y), 1])       # np.round, half to even; astype(int64)
    drivable = 0 < ij[0] < W and 0 < ij[1] < H and raster[ij[1], ij[0]] == 1

(row 0 and column 0 never count, as there). Rounding the city point first is not an affine map,
so the loader resamples the raster onto 1 m city-aligned cells centred on the integer city
points, with the rule's value at each centre: `DrivableMap.contains` then agrees with the rule
everywhere but on exact .5 city coordinates (rounded half up here, half to even there).
"""

from __future__ import annotations

import re
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from mpbench.core.errors import DataError
from mpbench.maps.cities import city_code
from mpbench.maps.raster import DrivableMap

CITY_IDS = {"PIT": 10314, "MIA": 10316}  #: argoverse-api's PITTSBURGH_ID, MIAMI_ID
MAP_DATE = "2019_05_28"
RASTER_LAYER = "driveable_area_mat"
TRANSFORM_LAYER = "npyimage_to_city_se2"
SUBFOLDER = "map_files"  #: where argoverse-api keeps its map files
SE2_ATOL = 1e-6  #: tolerance of the rigid-transform check
_NAME = re.compile(rf"^([A-Za-z]+)_(\d+)_({RASTER_LAYER}|{TRANSFORM_LAYER})_{MAP_DATE}\.npy$")
_CHUNK = 1 << 21  #: pixels resampled at a time (general rotations)
_NPY_MAGIC = b"\x93NUMPY"


def raster_name(city: str, city_id: int) -> str:
    return f"{city}_{city_id}_{RASTER_LAYER}_{MAP_DATE}.npy"


def transform_name(city: str, city_id: int) -> str:
    return f"{city}_{city_id}_{TRANSFORM_LAYER}_{MAP_DATE}.npy"


def vector_map_name(city: str, city_id: int) -> str:
    return f"pruned_argoverse_{city}_{city_id}_vector_map.xml"


def load_av1_maps(folder: Path) -> dict[str, DrivableMap]:
    """City code -> drivable map, for every city with a raster and transform in `folder` or its
    `map_files/`; centre lines from the city's vector-map XML beside them, if present."""
    folder = Path(folder)
    if not folder.is_dir():
        raise DataError(str(folder), "missing folder", "no such folder")
    found: dict[str, dict[str, Path]] = {}  # city code -> layer -> file
    for d in (folder, folder / SUBFOLDER):
        for f in sorted(d.iterdir()) if d.is_dir() else ():
            hit = _NAME.match(f.name)
            if not hit or not f.is_file():
                continue
            layers = found.setdefault(city_code(hit.group(1)), {})
            twin = layers.get(hit.group(3)) or next(
                (g for g in layers.values() if _NAME.match(g.name).group(2) != hit.group(2)), None
            )
            if twin is not None:
                raise DataError(
                    str(folder), "duplicate map", f"two maps of one city: {twin} and {f}"
                )
            layers[hit.group(3)] = f
    if not found:
        raise DataError(
            str(folder),
            "no map files",
            f"no *_{RASTER_LAYER}_{MAP_DATE}.npy here or in {SUBFOLDER}/",
        )
    maps = {}
    for city, layers in sorted(found.items()):
        for need, have in ((TRANSFORM_LAYER, RASTER_LAYER), (RASTER_LAYER, TRANSFORM_LAYER)):
            if need not in layers:
                f = layers[have]
                kind = "missing transform" if need == TRANSFORM_LAYER else "missing raster"
                raise DataError(str(f), kind, f"{f.name.replace(have, need)} is missing beside it")
        raster = _load_raster(layers[RASTER_LAYER])
        se2 = _load_transform(layers[TRANSFORM_LAYER])
        spelled, cid = _NAME.match(layers[RASTER_LAYER].name).group(1, 2)
        xml = layers[RASTER_LAYER].with_name(vector_map_name(spelled, int(cid)))
        lines = read_vector_map(xml) if xml.is_file() else ()
        maps[city] = official_raster_map(
            city, raster, se2, centerlines=lines, source=f"av1:{folder}"
        )
    return maps


def official_raster_map(
    city: str, raster: np.ndarray, city_to_image: np.ndarray, **kw
) -> DrivableMap:
    """A `DrivableMap` whose `contains` is argoverse-api's query rule on `raster` (H, W) with the
    transform `city_to_image` (3, 3) (the `npyimage_to_city_se2` file's matrix)."""
    h, w = raster.shape
    drivable = raster == 1
    m = np.asarray(city_to_image, np.float64)
    r, t = m[:2, :2], m[:2, 2]
    # Integer city points that can land on the valid image part [1, W) x [1, H), 1 m margin.
    corners = np.array([[1, 1], [w, 1], [w, h], [1, h]], np.float64)
    reach = (corners - t) @ r  # in the city frame (r orthonormal: r.T @ (p - t), row-wise)
    x0, y0 = np.floor(reach.min(axis=0)).astype(np.int64) - 1
    x1, y1 = np.ceil(reach.max(axis=0)).astype(np.int64) + 1
    xs = np.arange(x0, x1 + 1, dtype=np.float64)
    ys = np.arange(y0, y1 + 1, dtype=np.float64)
    out = np.zeros((len(ys), len(xs)), bool)
    if r[0, 1] == 0 and r[1, 0] == 0:  # axis-aligned (R = +-I): separable, exact
        u = np.floor(xs * r[0, 0] + t[0])
        v = np.floor(ys * r[1, 1] + t[1])
        cu, cv = (u >= 1) & (u < w), (v >= 1) & (v < h)
        out[np.ix_(cv, cu)] = drivable[np.ix_(v[cv].astype(np.int64), u[cu].astype(np.int64))]
    else:
        rows = max(1, _CHUNK // len(xs))
        for i in range(0, len(ys), rows):
            yy = ys[i : i + rows, None]
            u = np.floor(xs * r[0, 0] + yy * r[0, 1] + t[0])
            v = np.floor(xs * r[1, 0] + yy * r[1, 1] + t[1])
            ok = (u >= 1) & (u < w) & (v >= 1) & (v < h)
            block = np.zeros(ok.shape, bool)
            block[ok] = drivable[v[ok].astype(np.int64), u[ok].astype(np.int64)]
            out[i : i + rows] = block
    # Cell (row j, col i) holds the rule's value at the city point (x0 + i, y0 + j) and covers
    # [x0 + i - 0.5, x0 + i + 0.5) x [...]: floor(x - x0 + 0.5) = round-half-up(x) - x0.
    c2p = np.array([[1.0, 0.0, 0.5 - x0], [0.0, 1.0, 0.5 - y0], [0.0, 0.0, 1.0]])
    return DrivableMap(city=city_code(city), raster=out, city_to_pixel=c2p, **kw)


def _load_npy(path: Path) -> np.ndarray:
    """The array in a .npy file. Checked before reading: the magic string (np.load would also
    open a zip as .npz), no pickles, and, through the memory map, that the file holds all the
    bytes its header promises (so a truncated or forged header never allocates)."""
    try:
        with open(path, "rb") as f:
            magic = f.read(len(_NPY_MAGIC))
        if magic != _NPY_MAGIC:
            raise ValueError("no .npy magic string at the start")
        mapped = np.load(path, mmap_mode="r", allow_pickle=False)
        try:
            return np.array(mapped)
        finally:
            del mapped
    except (OSError, ValueError, EOFError) as e:
        reason = (str(e).strip().splitlines() or [type(e).__name__])[0]
        raise DataError(str(path), "corrupt npy", f"not a loadable .npy file ({reason})") from None


def _load_raster(path: Path) -> np.ndarray:
    a = _load_npy(path)
    if a.ndim != 2 or 0 in a.shape:
        raise DataError(str(path), "bad raster", f"a raster is a 2-D image, got shape {a.shape}")
    if a.dtype.kind not in "biuf":
        raise DataError(str(path), "bad raster", f"a raster holds numbers, got dtype {a.dtype}")
    return a


def _load_transform(path: Path) -> np.ndarray:
    a = _load_npy(path)
    if a.shape != (3, 3):
        raise DataError(str(path), "bad transform", f"an SE(2) matrix is 3x3, got shape {a.shape}")
    if a.dtype.kind not in "iuf":
        raise DataError(str(path), "bad transform", f"an SE(2) matrix is numeric, not {a.dtype}")
    problem = se2_problem(a.astype(np.float64))
    if problem:
        raise DataError(str(path), "bad transform", f"not a rigid SE(2) transform: {problem}")
    return a.astype(np.float64)


def se2_problem(m: np.ndarray) -> str | None:
    """Why the 3x3 matrix `m` is not a rigid SE(2) transform, or None."""
    if not np.isfinite(m).all():
        return "non-finite entries"
    if not np.allclose(m[2], [0.0, 0.0, 1.0], atol=SE2_ATOL):
        return f"last row is {m[2].tolist()}, not [0, 0, 1]"
    r = m[:2, :2]
    if not np.allclose(r.T @ r, np.eye(2), atol=SE2_ATOL) or np.linalg.det(r) < 0:
        return f"the 2x2 part {r.tolist()} is not a rotation"
    return None


def write_av1_map(
    folder: Path,
    city: str,
    city_id: int,
    raster: np.ndarray,
    npyimage_to_city_se2: np.ndarray,
    centerlines: Sequence[np.ndarray] = (),
) -> None:
    """Write a city's raster (H, W) (nonzero/True = drivable; stored uint8 0/1) and SE(2) matrix
    (3, 3) as the official two .npy files in `folder`, and, if `centerlines` are given, the
    vector-map XML. The matrix is the file's: it maps city points to image points (u, v)."""
    raster = np.asarray(raster)
    m = np.asarray(npyimage_to_city_se2, np.float64)
    if raster.ndim != 2:
        raise ValueError(f"the raster must be 2-D, got shape {raster.shape}")
    if m.shape != (3, 3) or se2_problem(m):
        raise ValueError(f"not a 3x3 SE(2) matrix: {se2_problem(m) if m.shape == (3, 3) else m}")
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    np.save(folder / raster_name(city, city_id), (raster != 0).astype(np.uint8))
    np.save(folder / transform_name(city, city_id), m)
    if len(centerlines):
        write_vector_map(folder / vector_map_name(city, city_id), centerlines)


def write_vector_map(path: Path, centerlines: Sequence[np.ndarray]) -> None:
    """Lane centre lines (each (N, 2) metres) as an Argoverse 1 vector-map XML: one <node> per
    point, one <way lane_id> per line with its <tag>s and <nd ref> children."""
    root = ET.Element("ArgoverseVectorMap")
    ways = []
    node_id = 0
    for lane, line in enumerate(centerlines):
        refs = []
        for x, y in np.asarray(line, np.float64)[:, :2]:
            ET.SubElement(root, "node", id=str(node_id), x=repr(float(x)), y=repr(float(y)))
            refs.append(node_id)
            node_id += 1
        ways.append((lane, refs))
    tags = (("has_traffic_control", "False"), ("turn_direction", "NONE"))
    tags += (("is_intersection", "False"), ("l_neighbor_id", "None"), ("r_neighbor_id", "None"))
    for lane, refs in ways:
        way = ET.SubElement(root, "way", lane_id=str(lane))
        for k, v in tags:
            ET.SubElement(way, "tag", k=k, v=v)
        for ref in refs:
            ET.SubElement(way, "nd", ref=str(ref))
    ET.indent(root)
    ET.ElementTree(root).write(path, encoding="utf-8", xml_declaration=True)


def read_vector_map(path: Path) -> tuple[np.ndarray, ...]:
    """The lane centre lines (each (N, 2) metres, city frame) of an Argoverse 1 vector-map XML,
    in file order; lines of fewer than two points are dropped."""
    try:
        root = ET.parse(path).getroot()
    except (OSError, ET.ParseError) as e:
        raise DataError(str(path), "corrupt vector map", f"not readable XML ({e})") from None
    nodes: dict[int, tuple[float, float]] = {}
    try:
        for node in root.iter("node"):
            nodes[int(node.attrib["id"])] = (float(node.attrib["x"]), float(node.attrib["y"]))
    except (KeyError, ValueError) as e:
        raise DataError(
            str(path), "bad vector map", f"a <node> lacks a numeric id, x or y ({e})"
        ) from None
    lines = []
    for way in root.iter("way"):
        lane = way.attrib.get("lane_id", "?")
        try:
            refs = [int(nd.attrib["ref"]) for nd in way.iter("nd")]
            pts = [nodes[r] for r in refs]
        except (KeyError, ValueError) as e:
            raise DataError(
                str(path), "bad vector map", f"lane {lane}: a <nd> refers to no node ({e})"
            ) from None
        if len(pts) >= 2:
            line = np.array(pts, np.float64)
            if not np.isfinite(line).all():
                raise DataError(str(path), "bad vector map", f"lane {lane}: non-finite node")
            lines.append(line)
    return tuple(lines)
