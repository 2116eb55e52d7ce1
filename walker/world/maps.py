"""Static occupancy maps in ROS map_server format (SPEC 5 local grid inputs, SPEC 11 GMapping maps).

A map is a YAML file (`image`, `resolution`, `origin: [x, y, yaw]`, `negate`, `occupied_thresh`,
`free_thresh`, optional `mode`) and an 8-bit image beside it, as CONTRACTS.md "Maps" fixes it.
`load_map` follows map_server's rules, so a map made by GMapping + map_saver loads as it is:

* every pixel's colour channels are averaged to a shade ``a`` in 0..255 (alpha excluded), and
  ``a = 255 - a`` if `negate` is set;
* ``trinary`` (default): ``p = (255 - a) / 255``; occupied if ``p > occupied_thresh``, free if
  ``p < free_thresh``, unknown otherwise;
* ``scale``: as trinary, but the band between the thresholds is a known partial occupancy (not an
  obstacle here, since the map stores booleans); only fully transparent pixels in it are unknown;
* ``raw``: the shade itself is the occupancy in percent: occupied above
  ``100 * occupied_thresh`` (up to 100), unknown above 100 (255 is map_server's -1).

Map frame: `origin` is the pose of the lower-left corner of cell (0, 0) (yaw counter-clockwise);
row 0 of the grid is the bottom row of the image (the image is flipped vertically, as
map_server does), so row index grows with y and column index with x in the map's own axes.

Images are read without extra dependencies: PGM (P5 binary or P2 ASCII, 8 or 16 bit) with a small
reader and PNG (grey, grey+alpha, RGB, RGBA, palette; not interlaced) through `zlib`.
"""

from __future__ import annotations

import difflib
import importlib.resources
import math
import struct
import zlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np
import yaml
from numpy.typing import ArrayLike, NDArray

from walker.core.config import read_yaml
from walker.core.messages import Pose2D
from walker.errors import InputError, MapError

MapMode = Literal["trinary", "scale", "raw"]

_REQUIRED_KEYS = ("image", "resolution", "origin", "negate", "occupied_thresh", "free_thresh")
_MODES: tuple[str, ...] = ("trinary", "scale", "raw")

# Pixel values and thresholds map_saver writes; 205 lies between the thresholds (p = 0.196...).
FREE_PIXEL = 254
OCCUPIED_PIXEL = 0
UNKNOWN_PIXEL = 205
SAVE_OCCUPIED_THRESH = 0.65
SAVE_FREE_THRESH = 0.196

_WORLDS_PACKAGE = "walker.worlds"


@dataclass(frozen=True, eq=False)
class OccupancyMap:
    """A static occupancy grid in a map frame.

    Attributes:
        occupied: bool array, shape (height, width); True where a cell is an obstacle. Row 0 is
            the lowest y of the map (the bottom row of the image), column 0 the lowest x.
        unknown: bool array, same shape; True where a cell was never observed. A cell is never
            both occupied and unknown.
        resolution_m: cell side, metres.
        origin: pose of the lower-left corner of cell (0, 0) in the map frame (m, m, rad); a
            non-zero yaw rotates the whole grid about that corner.
        source: the YAML file the map was loaded from, or None. Not part of equality.

    The arrays are stored as read-only copies, so a map can be shared between components.
    Two maps are equal when their grids, resolution and origin are equal.
    """

    occupied: NDArray[np.bool_] = field(repr=False)
    unknown: NDArray[np.bool_] = field(repr=False)
    resolution_m: float
    origin: Pose2D
    source: Path | None = None

    def __post_init__(self) -> None:
        occ = np.array(self.occupied, dtype=bool)
        unk = np.array(self.unknown, dtype=bool)
        if occ.ndim != 2 or occ.size == 0:
            raise MapError(f"occupied must be a non-empty 2-D array, got shape {occ.shape}")
        if unk.shape != occ.shape:
            raise MapError(
                f"unknown must have the shape of occupied {occ.shape}, got {unk.shape}"
            )
        overlap = int(np.count_nonzero(occ & unk))
        if overlap:
            raise MapError(f"{overlap} cells are marked both occupied and unknown")
        res = self.resolution_m
        if isinstance(res, bool) or not isinstance(res, (int, float)) or not (
            math.isfinite(res) and res > 0
        ):
            raise MapError(f"resolution_m must be a number > 0, got {res!r}")
        if not isinstance(self.origin, Pose2D):
            raise MapError(f"origin must be a Pose2D, got {type(self.origin).__name__}")
        if not all(math.isfinite(v) for v in (self.origin.x_m, self.origin.y_m,
                                              self.origin.yaw_rad)):
            raise MapError(f"origin must be finite, got {self.origin}")
        occ.setflags(write=False)
        unk.setflags(write=False)
        object.__setattr__(self, "occupied", occ)
        object.__setattr__(self, "unknown", unk)
        object.__setattr__(self, "resolution_m", float(res))
        if self.source is not None:
            object.__setattr__(self, "source", Path(self.source))

    __hash__ = None  # type: ignore[assignment]  # arrays are not hashable

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, OccupancyMap):
            return NotImplemented
        return (
            self.resolution_m == other.resolution_m
            and self.origin == other.origin
            and self.occupied.shape == other.occupied.shape
            and bool(np.array_equal(self.occupied, other.occupied))
            and bool(np.array_equal(self.unknown, other.unknown))
        )

    def __repr__(self) -> str:
        h, w = self.shape
        return (
            f"OccupancyMap({h}x{w} cells, resolution_m={self.resolution_m}, "
            f"origin={self.origin}, occupied={int(self.occupied.sum())}, "
            f"unknown={int(self.unknown.sum())}, source={self.source})"
        )

    @property
    def shape(self) -> tuple[int, int]:
        """(height, width) in cells."""
        h, w = self.occupied.shape
        return int(h), int(w)

    @property
    def width_m(self) -> float:
        """Extent along the map's own x axis (columns), metres."""
        return self.shape[1] * self.resolution_m

    @property
    def height_m(self) -> float:
        """Extent along the map's own y axis (rows), metres."""
        return self.shape[0] * self.resolution_m

    @property
    def free(self) -> NDArray[np.bool_]:
        """Cells known to be free: neither occupied nor unknown, shape (height, width)."""
        return ~self.occupied & ~self.unknown

    def world_to_grid(self, x: ArrayLike, y: ArrayLike) -> tuple[NDArray[np.float64],
                                                                 NDArray[np.float64]]:
        """Map-frame points (m) to the grid's own frame: (u, v) in metres from the corner of
        cell (0, 0), u along the columns and v along the rows (the map frame rotated by -yaw)."""
        c, s = math.cos(self.origin.yaw_rad), math.sin(self.origin.yaw_rad)
        dx = np.asarray(x, dtype=np.float64) - self.origin.x_m
        dy = np.asarray(y, dtype=np.float64) - self.origin.y_m
        return c * dx + s * dy, -s * dx + c * dy

    def world_to_cell(self, x: ArrayLike, y: ArrayLike) -> tuple[NDArray[np.intp],
                                                                 NDArray[np.intp]]:
        """Cells containing map-frame points.

        Args:
            x, y: coordinates in the map frame, metres; scalars or arrays of one shape.

        Returns:
            (rows, cols): integer arrays of the broadcast shape; may be out of bounds (see
            `in_bounds`). A point on a cell boundary belongs to the cell above/right of it.
        """
        u, v = self.world_to_grid(x, y)
        res = self.resolution_m
        return np.floor(v / res).astype(np.intp), np.floor(u / res).astype(np.intp)

    def cell_to_world(self, rows: ArrayLike, cols: ArrayLike) -> tuple[NDArray[np.float64],
                                                                       NDArray[np.float64]]:
        """Map-frame coordinates (m) of cell centres; inverse of `world_to_cell`."""
        res = self.resolution_m
        u = (np.asarray(cols, dtype=np.float64) + 0.5) * res
        v = (np.asarray(rows, dtype=np.float64) + 0.5) * res
        c, s = math.cos(self.origin.yaw_rad), math.sin(self.origin.yaw_rad)
        return self.origin.x_m + c * u - s * v, self.origin.y_m + s * u + c * v

    def occupied_points(self) -> NDArray[np.float64]:
        """Map-frame centres (n, 2) of the occupied cells, for static-map fusion (SPEC 7)."""
        rows, cols = np.nonzero(self.occupied)
        x, y = self.cell_to_world(rows, cols)
        return np.stack([x, y], axis=1)

    @property
    def corners_m(self) -> NDArray[np.float64]:
        """The grid's four corners in the map frame (m), shape (4, 2), counter-clockwise in the
        grid's own frame: the origin corner, the end of the u (column) edge, the far corner and
        the end of the v (row) edge. With a yaw the grid is not axis-aligned in the map frame."""
        o = self.origin
        c, s = math.cos(o.yaw_rad), math.sin(o.yaw_rad)
        u = np.array([0.0, self.width_m, self.width_m, 0.0])
        v = np.array([0.0, 0.0, self.height_m, self.height_m])
        return np.stack([o.x_m + c * u - s * v, o.y_m + s * u + c * v], axis=1)

    def describe_extent(self) -> str:
        """The area the grid covers, for messages.

        Axis-aligned bounds (x, y in the map frame) when the origin has no yaw. Otherwise the
        bounds in the grid's own frame (u along the columns, v along the rows, from the origin
        corner) and the four map-frame corners, since x/y bounds would describe a different
        rectangle.
        """
        o = self.origin
        if o.yaw_rad == 0.0:
            return (f"x {_num(o.x_m)}..{_num(o.x_m + self.width_m)} m, "
                    f"y {_num(o.y_m)}..{_num(o.y_m + self.height_m)} m")
        corners = ", ".join(f"({_num(x)}, {_num(y)})" for x, y in self.corners_m)
        return (f"u 0..{_num(self.width_m)} m, v 0..{_num(self.height_m)} m in its grid frame "
                f"(origin ({_num(o.x_m)}, {_num(o.y_m)}) rotated by "
                f"{_num(math.degrees(o.yaw_rad))} deg), map-frame corners {corners}")

    def locate(self, x_m: float, y_m: float, what: str = "pose") -> tuple[int, int]:
        """The (row, col) of the cell holding one map-frame point (m), or an error.

        Args:
            x_m, y_m: the point in the map frame, metres.
            what: how the message names the point, e.g. "pose" or "/maps/lab.yaml: pose".

        Raises:
            InputError: the point is off the grid; the message gives the grid's extent
                (`describe_extent`) and, for a rotated grid, the point's own grid coordinates.
        """
        rows, cols = self.world_to_cell(x_m, y_m)
        row, col = int(rows), int(cols)
        if bool(self.in_bounds(row, col)):
            return row, col
        where = ""
        if self.origin.yaw_rad != 0.0:
            u, v = self.world_to_grid(x_m, y_m)
            where = f"; the pose is at u {_num(float(u))}, v {_num(float(v))} m in the grid frame"
        raise InputError(f"{what} ({x_m:g}, {y_m:g}) is off the map, which covers "
                         f"{self.describe_extent()}{where}")

    def in_bounds(self, rows: ArrayLike, cols: ArrayLike) -> NDArray[np.bool_]:
        """True where (rows, cols) index a cell of the grid (element-wise)."""
        r = np.asarray(rows)
        c = np.asarray(cols)
        h, w = self.shape
        return (r >= 0) & (r < h) & (c >= 0) & (c < w)

    def any_occupied_near(self, x: float, y: float, radius_m: float) -> bool:
        """Whether any occupied cell lies in the grid-aligned square of half-side `radius_m`
        (plus one cell) around one map-frame point: a cheap, conservative test, False only when
        every point within `radius_m` falls in a cell that is not occupied (or off the grid)."""
        # Scalar math (the simulator asks this at 100 Hz): world_to_grid for one point.
        o = self.origin
        c, s = math.cos(o.yaw_rad), math.sin(o.yaw_rad)
        dx, dy = x - o.x_m, y - o.y_m
        u, v = c * dx + s * dy, -s * dx + c * dy
        res = self.resolution_m
        reach = radius_m / res + 1.0
        h, w = self.shape
        r0, r1 = max(int(math.floor(v / res - reach)), 0), min(int(math.ceil(v / res + reach)), h)
        c0, c1 = max(int(math.floor(u / res - reach)), 0), min(int(math.ceil(u / res + reach)), w)
        return r0 < r1 and c0 < c1 and bool(self.occupied[r0:r1, c0:c1].any())

    def is_occupied_at(self, x: ArrayLike, y: ArrayLike) -> NDArray[np.bool_]:
        """Whether map-frame points (m) fall in occupied cells; outside the grid is not occupied.

        Returns:
            bool array of the broadcast shape of x and y.
        """
        rows, cols = self.world_to_cell(x, y)
        inside = self.in_bounds(rows, cols)
        h, w = self.shape
        hit = self.occupied[np.clip(rows, 0, h - 1), np.clip(cols, 0, w - 1)]
        return np.asarray(hit & inside)


def _num(value: float) -> str:
    """A length or angle for messages: %g of the value rounded to 1e-6, so that cos(90 deg)
    ~ 6e-17 prints as 0, and never '-0'."""
    return f"{round(value, 6) + 0.0:g}"


# --------------------------------------------------------------------------- YAML


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def _read_yaml(path: Path) -> Any:
    return read_yaml(path, MapError, "map YAML")


@dataclass(frozen=True)
class _MapMeta:
    image: Path
    resolution_m: float
    origin: Pose2D
    negate: bool
    occupied_thresh: float
    free_thresh: float
    mode: str


def _parse_meta(path: Path, data: Any) -> _MapMeta:
    if not isinstance(data, dict):
        raise MapError(
            f"{path}: expected a mapping with keys {', '.join(_REQUIRED_KEYS)}, "
            f"got {type(data).__name__}"
        )
    for key in _REQUIRED_KEYS:
        if key not in data:
            raise MapError(
                f"{path}: missing key {key!r} (a map_server map needs "
                f"{', '.join(_REQUIRED_KEYS)})"
            )

    image = data["image"]
    if not isinstance(image, str) or not image.strip():
        raise MapError(f"{path}: key 'image': expected an image file name, got {image!r}")

    res = data["resolution"]
    if not _is_number(res) or res <= 0:
        raise MapError(
            f"{path}: key 'resolution': expected a number > 0 (metres per cell), got {res!r}"
        )

    origin = data["origin"]
    if (not isinstance(origin, (list, tuple)) or len(origin) != 3
            or not all(_is_number(v) for v in origin)):
        raise MapError(
            f"{path}: key 'origin': expected [x, y, yaw] (three numbers, m, m, rad), got {origin!r}"
        )

    negate = data["negate"]
    if isinstance(negate, bool):
        negate_flag = negate
    elif isinstance(negate, int) and negate in (0, 1):
        negate_flag = bool(negate)
    else:
        raise MapError(f"{path}: key 'negate': expected 0 or 1, got {negate!r}")

    thresholds = {}
    for key in ("occupied_thresh", "free_thresh"):
        value = data[key]
        if not _is_number(value) or not 0.0 <= value <= 1.0:
            raise MapError(f"{path}: key {key!r}: expected a number in [0, 1], got {value!r}")
        thresholds[key] = float(value)
    if thresholds["free_thresh"] > thresholds["occupied_thresh"]:
        raise MapError(
            f"{path}: keys 'free_thresh' and 'occupied_thresh': expected free_thresh <= "
            f"occupied_thresh, got {thresholds['free_thresh']} > {thresholds['occupied_thresh']}"
        )

    mode = data.get("mode", "trinary")
    if mode not in _MODES:
        close = difflib.get_close_matches(str(mode), _MODES, n=1)
        hint = f"; did you mean {close[0]!r}?" if close else ""
        raise MapError(
            f"{path}: key 'mode': expected one of {', '.join(_MODES)}, got {mode!r}{hint}"
        )

    image_path = Path(image)
    if not image_path.is_absolute():
        image_path = path.parent / image_path
    return _MapMeta(
        image=image_path,
        resolution_m=float(res),
        origin=Pose2D(float(origin[0]), float(origin[1]), float(origin[2])),
        negate=negate_flag,
        occupied_thresh=thresholds["occupied_thresh"],
        free_thresh=thresholds["free_thresh"],
        mode=str(mode),
    )


# --------------------------------------------------------------------------- images


class _ImageError(Exception):
    """Image decoding failure; `load_map` adds the YAML and image paths."""


@dataclass(frozen=True)
class _Image:
    """Decoded image, top row first: shade = mean of colour channels (0..255), optional alpha."""

    shade: NDArray[np.float64]
    alpha: NDArray[np.uint8] | None


def _pgm_tokens(data: bytes, count: int, pos: int) -> tuple[list[bytes], int]:
    """Read `count` whitespace-separated header tokens, skipping '#' comments."""
    tokens: list[bytes] = []
    n = len(data)
    while len(tokens) < count:
        while pos < n and data[pos] in b" \t\r\n\f\v":
            pos += 1
        if pos < n and data[pos] == ord("#"):
            while pos < n and data[pos] not in b"\r\n":
                pos += 1
            continue
        start = pos
        while pos < n and data[pos] not in b" \t\r\n\f\v#":
            pos += 1
        if start == pos:
            raise _ImageError("truncated PGM header")
        tokens.append(data[start:pos])
    return tokens, pos


def _decode_pgm(data: bytes) -> _Image:
    magic = data[:2]
    (w_tok, h_tok, max_tok), pos = _pgm_tokens(data, 3, 2)
    try:
        width, height, maxval = int(w_tok), int(h_tok), int(max_tok)
    except ValueError:
        raise _ImageError(
            f"bad PGM header: width, height and maxval must be integers, got "
            f"{w_tok!r} {h_tok!r} {max_tok!r}"
        ) from None
    if width <= 0 or height <= 0:
        raise _ImageError(f"bad PGM size {width}x{height}")
    if not 0 < maxval < 65536:
        raise _ImageError(f"bad PGM maxval {maxval} (expected 1..65535)")
    n = width * height
    if magic == b"P5":
        # Exactly one whitespace byte separates the header from the raster.
        pos += 1
        itemsize = 1 if maxval < 256 else 2
        raster = data[pos:pos + n * itemsize]
        if len(raster) < n * itemsize:
            raise _ImageError(
                f"truncated PGM: expected {n * itemsize} bytes of pixel data for "
                f"{width}x{height}, found {len(raster)}"
            )
        values = np.frombuffer(raster, dtype=np.uint8 if itemsize == 1 else ">u2")
    else:
        fields = data[pos:].split()
        if len(fields) < n:
            raise _ImageError(
                f"truncated PGM: expected {n} pixel values for {width}x{height}, "
                f"found {len(fields)}"
            )
        try:
            values = np.array([int(f) for f in fields[:n]], dtype=np.int64)
        except ValueError:
            raise _ImageError("bad P2 PGM: pixel values must be integers") from None
    if int(values.max()) > maxval:
        raise _ImageError(f"PGM pixel value {int(values.max())} exceeds maxval {maxval}")
    shade = values.reshape(height, width).astype(np.float64)
    if maxval != 255:
        shade = shade * (255.0 / maxval)
    return _Image(shade=shade, alpha=None)


_PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
_PNG_CHANNELS = {0: 1, 2: 3, 3: 1, 4: 2, 6: 4}
_PNG_DEPTHS = {0: (1, 2, 4, 8, 16), 2: (8, 16), 3: (1, 2, 4, 8), 4: (8, 16), 6: (8, 16)}


def _png_unfilter(raw: bytes, height: int, stride: int, bpp: int) -> NDArray[np.uint8]:
    """Undo the PNG per-scanline filters (RFC 2083 section 6)."""
    need = height * (stride + 1)
    if len(raw) < need:
        raise _ImageError(
            f"truncated PNG: expected {need} bytes of image data, found {len(raw)}"
        )
    lines = np.frombuffer(raw[:need], dtype=np.uint8).reshape(height, stride + 1)
    out = np.zeros((height, stride), dtype=np.uint8)
    prior = np.zeros(stride, dtype=np.uint8)
    for y in range(height):
        ftype = int(lines[y, 0])
        line = lines[y, 1:].copy()
        if ftype == 0:
            pass
        elif ftype == 1 and stride % bpp == 0:
            line = np.cumsum(line.reshape(-1, bpp), axis=0, dtype=np.uint8).reshape(-1)
        elif ftype == 2:
            line = line + prior
        elif ftype in (1, 3, 4):
            # Sub (odd strides), Average and Paeth depend on the byte just decoded: sequential.
            cur = bytearray(line.tobytes())
            up = prior.tobytes()
            for i in range(stride):
                left = cur[i - bpp] if i >= bpp else 0
                if ftype == 1:
                    pred = left
                elif ftype == 3:
                    pred = (left + up[i]) >> 1
                else:
                    upper_left = up[i - bpp] if i >= bpp else 0
                    p = left + up[i] - upper_left
                    pa, pb, pc = abs(p - left), abs(p - up[i]), abs(p - upper_left)
                    pred = left if pa <= pb and pa <= pc else (up[i] if pb <= pc else upper_left)
                cur[i] = (cur[i] + pred) & 0xFF
            line = np.frombuffer(bytes(cur), dtype=np.uint8)
        else:
            raise _ImageError(f"bad PNG filter type {ftype} on row {y}")
        out[y] = line
        prior = out[y]
    return out


def _decode_png(data: bytes) -> _Image:
    pos = len(_PNG_SIGNATURE)
    header: tuple[int, ...] | None = None
    idat: list[bytes] = []
    palette: bytes | None = None
    trns: bytes | None = None
    ended = False
    while pos < len(data):
        if pos + 8 > len(data):
            raise _ImageError("truncated PNG: incomplete chunk header")
        length, ctype = struct.unpack(">I4s", data[pos:pos + 8])
        body = data[pos + 8:pos + 8 + length]
        crc = data[pos + 8 + length:pos + 12 + length]
        if len(body) < length or len(crc) < 4:
            raise _ImageError(f"truncated PNG: chunk {ctype.decode('latin-1')!r} is cut short")
        if zlib.crc32(ctype + body) != struct.unpack(">I", crc)[0]:
            raise _ImageError(f"corrupt PNG: bad CRC in chunk {ctype.decode('latin-1')!r}")
        pos += 12 + length
        if ctype == b"IHDR":
            if length != 13:
                raise _ImageError("corrupt PNG: IHDR must be 13 bytes")
            header = struct.unpack(">IIBBBBB", body)
        elif ctype == b"PLTE":
            palette = body
        elif ctype == b"tRNS":
            trns = body
        elif ctype == b"IDAT":
            idat.append(body)
        elif ctype == b"IEND":
            ended = True
            break
    if header is None:
        raise _ImageError("corrupt PNG: no IHDR chunk")
    if not ended:
        raise _ImageError("truncated PNG: no IEND chunk")
    width, height, depth, ctype_, _compression, _filter, interlace = header
    if ctype_ not in _PNG_CHANNELS or depth not in _PNG_DEPTHS[ctype_]:
        raise _ImageError(f"unsupported PNG colour type {ctype_} with bit depth {depth}")
    if interlace:
        raise _ImageError("interlaced PNG is not supported; save the image without interlacing")
    if width == 0 or height == 0:
        raise _ImageError(f"bad PNG size {width}x{height}")
    try:
        raw = zlib.decompress(b"".join(idat))
    except zlib.error as exc:
        raise _ImageError(f"corrupt or truncated PNG image data ({exc})") from None

    channels = _PNG_CHANNELS[ctype_]
    bits = channels * depth
    stride = (width * bits + 7) // 8
    rows = _png_unfilter(raw, height, stride, max(1, bits // 8))

    if depth < 8:
        per_byte = 8 // depth
        samples = np.unpackbits(rows, axis=1).reshape(height, stride * per_byte, depth)
        weights = (1 << np.arange(depth - 1, -1, -1)).astype(np.uint16)
        px = (samples.astype(np.uint16) * weights).sum(axis=2)[:, :width]
        pixels = px.reshape(height, width, 1)
    elif depth == 16:
        px16 = rows.view(">u2").reshape(height, width, channels).astype(np.float64)
        pixels = np.rint(px16 / 257.0)
    else:
        pixels = rows.reshape(height, width, channels)

    alpha: NDArray[np.uint8] | None = None
    if ctype_ == 3:
        if palette is None or len(palette) % 3:
            raise _ImageError("corrupt PNG: palette image without a valid PLTE chunk")
        lut = np.frombuffer(palette, dtype=np.uint8).reshape(-1, 3)
        index = pixels[..., 0].astype(np.intp)
        if int(index.max()) >= lut.shape[0]:
            raise _ImageError("corrupt PNG: pixel refers past the end of the palette")
        shade = lut[index].astype(np.float64).mean(axis=2)
        if trns is not None:
            alpha_lut = np.full(lut.shape[0], 255, dtype=np.uint8)
            alpha_lut[:min(len(trns), lut.shape[0])] = np.frombuffer(trns, dtype=np.uint8)[
                :lut.shape[0]]
            alpha = alpha_lut[index]
        return _Image(shade=shade, alpha=alpha)
    if ctype_ == 0 and depth < 8:
        return _Image(shade=pixels[..., 0].astype(np.float64) * (255.0 / ((1 << depth) - 1)),
                      alpha=None)
    has_alpha = ctype_ in (4, 6)
    colour = pixels[..., : channels - 1] if has_alpha else pixels
    if has_alpha:
        alpha = np.asarray(pixels[..., -1], dtype=np.uint8)
    return _Image(shade=np.asarray(colour, dtype=np.float64).mean(axis=2), alpha=alpha)


def _read_image(path: Path) -> _Image:
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise _ImageError(f"cannot read image ({exc.strerror or exc})") from None
    if data[:2] in (b"P5", b"P2"):
        return _decode_pgm(data)
    if data[:8] == _PNG_SIGNATURE:
        return _decode_png(data)
    raise _ImageError(
        f"unsupported image format (expected a PGM P5/P2 or a PNG file), starts with {data[:8]!r}"
    )


def _classify(img: _Image, meta: _MapMeta) -> tuple[NDArray[np.bool_], NDArray[np.bool_]]:
    """map_server's pixel rules; returns (occupied, unknown) in image row order."""
    shade = 255.0 - img.shade if meta.negate else img.shade
    if meta.mode == "raw":
        value = np.floor(shade)
        unknown = value > 100.0
        occupied = (value > 100.0 * meta.occupied_thresh) & ~unknown
        return occupied, unknown
    p = (255.0 - shade) / 255.0
    occupied = p > meta.occupied_thresh
    between = ~occupied & ~(p < meta.free_thresh)
    if meta.mode == "trinary":
        return occupied, between
    if img.alpha is None:
        return occupied, np.zeros_like(occupied)
    return occupied, between & (img.alpha == 0)


# --------------------------------------------------------------------------- public API


def load_map(yaml_path: str | Path) -> OccupancyMap:
    """Load a map_server map (YAML + PGM/PNG image).

    Args:
        yaml_path: the map's YAML file; a relative `image` is resolved against its folder.

    Returns:
        The map, with row 0 at the lowest y (image flipped vertically) and `source` set.

    Raises:
        MapError: the YAML is missing, malformed or lacks a key or has a value of the wrong type
            or range (the message names the file and the key), or the image is missing,
            unreadable, truncated or in an unsupported format (the message names both files).
    """
    path = Path(yaml_path)
    meta = _parse_meta(path, _read_yaml(path))
    try:
        img = _read_image(meta.image)
    except _ImageError as exc:
        raise MapError(f"{path}: key 'image': {meta.image}: {exc}") from None
    occupied, unknown = _classify(img, meta)
    return OccupancyMap(
        occupied=occupied[::-1],
        unknown=unknown[::-1],
        resolution_m=meta.resolution_m,
        origin=meta.origin,
        source=path,
    )


def save_map(occ_map: OccupancyMap, yaml_path: str | Path, *, comment: str | None = None) -> Path:
    """Write a map as map_server YAML + binary PGM beside it (same stem, `.pgm`).

    Pixels: free 254, occupied 0, unknown 205, with trinary thresholds 0.65 / 0.196 (what
    map_saver writes), so `load_map(save_map(m, p)) == m`.

    Args:
        occ_map: the map to write.
        yaml_path: destination YAML file; its folder must exist.
        comment: optional text written as '#' comment lines at the top of the YAML.

    Returns:
        The path of the PGM written.

    Raises:
        MapError: a file cannot be written.
    """
    path = Path(yaml_path)
    pgm_path = path.with_suffix(".pgm")
    pixels = np.full(occ_map.shape, FREE_PIXEL, dtype=np.uint8)
    pixels[occ_map.unknown] = UNKNOWN_PIXEL
    pixels[occ_map.occupied] = OCCUPIED_PIXEL
    h, w = occ_map.shape
    header = f"P5\n# CREATOR: walker.world.maps {occ_map.resolution_m:.3f} m/pix\n{w} {h}\n255\n"
    meta = {
        "image": pgm_path.name,
        "resolution": occ_map.resolution_m,
        "origin": [occ_map.origin.x_m, occ_map.origin.y_m, occ_map.origin.yaw_rad],
        "negate": 0,
        "occupied_thresh": SAVE_OCCUPIED_THRESH,
        "free_thresh": SAVE_FREE_THRESH,
        "mode": "trinary",
    }
    # PyYAML writes floats with repr precision, so the origin and resolution round-trip exactly.
    text = yaml.safe_dump(meta, sort_keys=False, default_flow_style=None)
    if comment:
        text = "".join(f"# {line}".rstrip() + "\n" for line in comment.splitlines()) + text
    try:
        pgm_path.write_bytes(header.encode("ascii") + pixels[::-1].tobytes())
        path.write_text(text, encoding="utf-8")
    except OSError as exc:
        raise MapError(f"{path}: cannot write map ({exc.strerror or exc})") from None
    return pgm_path


def _normalise_name(name: str) -> str:
    key = name.strip()
    for suffix in (".yaml", ".yml"):
        if key.lower().endswith(suffix):
            key = key[: -len(suffix)]
    return key.lower().replace("-", "_").replace(" ", "_")


def shipped_map_names() -> list[str]:
    """Names of the maps shipped in `walker.worlds` (YAML stems), sorted."""
    root = importlib.resources.files(_WORLDS_PACKAGE)
    return sorted(
        entry.name[: -len(".yaml")]
        for entry in root.iterdir()
        if entry.name.endswith(".yaml") and entry.is_file()
    )


def shipped_map(name: str) -> Path:
    """Path of the YAML of a map shipped in `walker.worlds`.

    Args:
        name: map name; case, '-' versus '_' and a '.yaml' suffix do not matter
            (`t_junction`, `T-Junction` and `t_junction.yaml` are the same map).

    Raises:
        MapError: no shipped map has that name; the message lists the available maps and
            suggests the closest one.
    """
    key = _normalise_name(name)
    names = shipped_map_names()
    if key in names:
        return Path(str(importlib.resources.files(_WORLDS_PACKAGE) / f"{key}.yaml"))
    close = difflib.get_close_matches(key, names, n=1)
    hint = f"; did you mean {close[0]!r}?" if close else ""
    raise MapError(
        f"unknown map {name!r}{hint} (available: {', '.join(names) or 'none'})"
    )
