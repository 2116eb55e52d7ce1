"""map_server map I/O (walker.world.maps): pixel semantics, frames, round trip, errors, shipped
maps."""

from __future__ import annotations

import math
import struct
import zlib
from pathlib import Path

import numpy as np
import pytest

from walker.core.messages import Pose2D
from walker.errors import MapError
from walker.world.maps import OccupancyMap, load_map, save_map, shipped_map, shipped_map_names
from walker.worlds import build_maps

SHIPPED = ["bathroom", "corridor", "corridor_end", "corridor_obstacles", "crossroads", "doorway",
           "doorway_80", "kitchen", "lab", "narrow_corridor", "office", "open_hall", "pillar",
           "straight_wall", "t_junction"]


def write_pgm(path: Path, rows: list[list[int]], maxval: int = 255, ascii_: bool = False,
              comment: str = "# made by hand") -> Path:
    """PGM with `rows` top row first, as an image editor shows it."""
    h, w = len(rows), len(rows[0])
    if ascii_:
        body = "\n".join(" ".join(str(v) for v in r) for r in rows).encode()
        path.write_bytes(f"P2\n{comment}\n{w} {h}\n{maxval}\n".encode() + body + b"\n")
    else:
        dtype = np.uint8 if maxval < 256 else ">u2"
        raster = np.array(rows, dtype=dtype).tobytes()
        path.write_bytes(f"P5\n{comment}\n{w} {h}\n{maxval}\n".encode() + raster)
    return path


def write_yaml(path: Path, image: str = "map.pgm", **overrides: object) -> Path:
    keys: dict[str, object] = {
        "image": image,
        "resolution": 0.5,
        "origin": "[0.0, 0.0, 0.0]",
        "negate": 0,
        "occupied_thresh": 0.65,
        "free_thresh": 0.196,
    }
    keys.update(overrides)
    lines = [f"{k}: {v}" for k, v in keys.items() if v is not _DROP]
    path.write_text("\n".join(lines) + "\n")
    return path


_DROP = object()


def _paeth(a: int, b: int, c: int) -> int:
    p = a + b - c
    pa, pb, pc = abs(p - a), abs(p - b), abs(p - c)
    return a if pa <= pb and pa <= pc else (b if pb <= pc else c)


def write_png(path: Path, pixels: np.ndarray, colour_type: int, filters: list[int],
              palette: list[tuple[int, int, int]] | None = None,
              trns: bytes | None = None) -> Path:
    """8-bit PNG encoder with explicit per-row filter types (to exercise every unfilter)."""
    px = np.asarray(pixels, dtype=np.uint8)
    h, w = px.shape[:2]
    bpp = 1 if px.ndim == 2 else px.shape[2]
    raw = bytearray()
    prior = [0] * (w * bpp)
    for y in range(h):
        line = [int(v) for v in px[y].reshape(-1)]
        f = filters[y % len(filters)]
        out = []
        for i, x in enumerate(line):
            left = line[i - bpp] if i >= bpp else 0
            up = prior[i]
            ul = prior[i - bpp] if i >= bpp else 0
            pred = [0, left, up, (left + up) >> 1, _paeth(left, up, ul)][f]
            out.append((x - pred) & 0xFF)
        raw.append(f)
        raw.extend(out)
        prior = line

    def chunk(kind: bytes, body: bytes) -> bytes:
        return struct.pack(">I", len(body)) + kind + body + struct.pack(
            ">I", zlib.crc32(kind + body))

    data = b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, colour_type,
                                                             0, 0, 0))
    if palette is not None:
        data += chunk(b"PLTE", bytes(v for rgb in palette for v in rgb))
    if trns is not None:
        data += chunk(b"tRNS", trns)
    data += chunk(b"IDAT", zlib.compress(bytes(raw))) + chunk(b"IEND", b"")
    path.write_bytes(data)
    return path


# Shades chosen around the default thresholds: p = (255 - shade) / 255.
#   0 -> 1.0 occ, 89 -> 0.651 occ, 90 -> 0.647 unknown, 205 -> 0.19608 unknown,
#   206 -> 0.19216 free, 254 -> 0.0039 free
TOP = [0, 89, 90, 205]
BOTTOM = [206, 254, 255, 0]
OCC_TRINARY = np.array([[False, False, False, True],    # row 0 = image bottom row
                        [True, True, False, False]])
UNK_TRINARY = np.array([[False, False, False, False],
                        [False, False, True, True]])


def test_trinary_semantics_and_row_flip(tmp_path: Path) -> None:
    write_pgm(tmp_path / "map.pgm", [TOP, BOTTOM])
    m = load_map(write_yaml(tmp_path / "map.yaml"))
    assert m.shape == (2, 4)
    np.testing.assert_array_equal(m.occupied, OCC_TRINARY)
    np.testing.assert_array_equal(m.unknown, UNK_TRINARY)
    assert m.resolution_m == 0.5
    assert m.origin == Pose2D(0.0, 0.0, 0.0)
    assert m.source == tmp_path / "map.yaml"
    assert m.width_m == 2.0 and m.height_m == 1.0


def test_mode_trinary_explicit_equals_default(tmp_path: Path) -> None:
    write_pgm(tmp_path / "map.pgm", [TOP, BOTTOM])
    a = load_map(write_yaml(tmp_path / "a.yaml"))
    b = load_map(write_yaml(tmp_path / "b.yaml", mode="trinary"))
    assert a == b


def test_negate_inverts_shades(tmp_path: Path) -> None:
    # negate: shade -> 255 - shade, so 0 -> 255 free, 89 -> 166 (p 0.349) unknown,
    # 90 -> 165 (p 0.353) unknown, 205 -> 50 (p 0.804) occ, 206 -> 49 occ, 254 -> 1 occ,
    # 255 -> 0 occ.
    write_pgm(tmp_path / "map.pgm", [TOP, BOTTOM])
    m = load_map(write_yaml(tmp_path / "map.yaml", negate=1))
    np.testing.assert_array_equal(m.occupied, [[True, True, True, False],
                                               [False, False, False, True]])
    np.testing.assert_array_equal(m.unknown, [[False, False, False, False],
                                              [False, True, True, False]])


def test_negate_accepts_yaml_booleans(tmp_path: Path) -> None:
    write_pgm(tmp_path / "map.pgm", [TOP, BOTTOM])
    assert load_map(write_yaml(tmp_path / "a.yaml", negate="true")) == load_map(
        write_yaml(tmp_path / "b.yaml", negate=1))


def test_scale_mode_between_thresholds_is_known(tmp_path: Path) -> None:
    write_pgm(tmp_path / "map.pgm", [TOP, BOTTOM])
    m = load_map(write_yaml(tmp_path / "map.yaml", mode="scale"))
    np.testing.assert_array_equal(m.occupied, OCC_TRINARY)
    assert not m.unknown.any()


def test_scale_mode_transparent_between_thresholds_is_unknown(tmp_path: Path) -> None:
    # grey+alpha, one row: (shade, alpha). Only a transparent pixel in the middle band is
    # unknown; a transparent black pixel stays occupied and a transparent white one free.
    px = np.array([[[128, 0], [128, 255], [0, 0], [254, 0]]], dtype=np.uint8)
    write_png(tmp_path / "map.png", px, colour_type=4, filters=[0])
    m = load_map(write_yaml(tmp_path / "map.yaml", image="map.png", mode="scale"))
    np.testing.assert_array_equal(m.occupied, [[False, False, True, False]])
    np.testing.assert_array_equal(m.unknown, [[True, False, False, False]])
    # Trinary ignores alpha: 128 (p 0.498) is unknown whatever its alpha.
    t = load_map(write_yaml(tmp_path / "t.yaml", image="map.png"))
    np.testing.assert_array_equal(t.unknown, [[True, True, False, False]])


def test_raw_mode_uses_shade_as_percent(tmp_path: Path) -> None:
    # raw: value = shade; occupied if 65 < value <= 100; unknown above 100 (255 is -1).
    write_pgm(tmp_path / "map.pgm", [[0, 65, 66, 100, 101, 255]])
    m = load_map(write_yaml(tmp_path / "map.yaml", mode="raw"))
    np.testing.assert_array_equal(m.occupied, [[False, False, True, True, False, False]])
    np.testing.assert_array_equal(m.unknown, [[False, False, False, False, True, True]])


def test_p2_ascii_and_other_maxval(tmp_path: Path) -> None:
    write_pgm(tmp_path / "p5.pgm", [TOP, BOTTOM])
    write_pgm(tmp_path / "p2.pgm", [TOP, BOTTOM], ascii_=True)
    assert load_map(write_yaml(tmp_path / "a.yaml", image="p2.pgm")) == load_map(
        write_yaml(tmp_path / "b.yaml", image="p5.pgm"))
    # maxval 15: shade = 255 v / 15, so 15 -> free, 0 -> occupied, 8 -> 136 (p 0.467) unknown.
    write_pgm(tmp_path / "m15.pgm", [[15, 0, 8]], maxval=15)
    m = load_map(write_yaml(tmp_path / "c.yaml", image="m15.pgm"))
    np.testing.assert_array_equal(m.occupied, [[False, True, False]])
    np.testing.assert_array_equal(m.unknown, [[False, False, True]])
    # 16-bit: 65535 free, 0 occupied.
    write_pgm(tmp_path / "m16.pgm", [[65535, 0]], maxval=65535)
    m = load_map(write_yaml(tmp_path / "d.yaml", image="m16.pgm"))
    np.testing.assert_array_equal(m.occupied, [[False, True]])


def test_pgm_header_comment_between_fields(tmp_path: Path) -> None:
    (tmp_path / "map.pgm").write_bytes(b"P5 # a\n2 # width\n1\n# max next\n255\n" +
                                       bytes([0, 254]))
    m = load_map(write_yaml(tmp_path / "map.yaml"))
    np.testing.assert_array_equal(m.occupied, [[True, False]])


@pytest.mark.parametrize("filters", [[0], [1], [2], [3], [4], [0, 1, 2, 3, 4]])
def test_png_grey_every_filter(tmp_path: Path, filters: list[int]) -> None:
    rows = [TOP, BOTTOM]
    write_png(tmp_path / "map.png", np.array(rows), colour_type=0, filters=filters)
    m = load_map(write_yaml(tmp_path / "map.yaml", image="map.png"))
    np.testing.assert_array_equal(m.occupied, OCC_TRINARY)
    np.testing.assert_array_equal(m.unknown, UNK_TRINARY)


@pytest.mark.parametrize("filters", [[0], [1, 3], [4, 2]])
def test_png_rgb_averages_channels(tmp_path: Path, filters: list[int]) -> None:
    # (0, 0, 255): mean 85, p 0.667 -> occupied; (254, 254, 254) free; (255, 0, 255): mean 170,
    # p 0.333 -> unknown. RGBA with opaque alpha must read the same.
    rgb = np.array([[[0, 0, 255], [254, 254, 254], [255, 0, 255]]], dtype=np.uint8)
    write_png(tmp_path / "rgb.png", rgb, colour_type=2, filters=filters)
    rgba = np.concatenate([rgb, np.full((1, 3, 1), 255, np.uint8)], axis=2)
    write_png(tmp_path / "rgba.png", rgba, colour_type=6, filters=filters)
    for name in ("rgb", "rgba"):
        m = load_map(write_yaml(tmp_path / f"{name}.yaml", image=f"{name}.png"))
        np.testing.assert_array_equal(m.occupied, [[True, False, False]])
        np.testing.assert_array_equal(m.unknown, [[False, False, True]])


def test_png_palette(tmp_path: Path) -> None:
    palette = [(254, 254, 254), (0, 0, 0), (205, 205, 205)]
    write_png(tmp_path / "map.png", np.array([[0, 1, 2, 1]]), colour_type=3, filters=[1],
              palette=palette)
    m = load_map(write_yaml(tmp_path / "map.yaml", image="map.png"))
    np.testing.assert_array_equal(m.occupied, [[False, True, False, True]])
    np.testing.assert_array_equal(m.unknown, [[False, False, True, False]])


def test_origin_and_cells_without_yaw(tmp_path: Path) -> None:
    m = OccupancyMap(occupied=np.zeros((4, 6), bool), unknown=np.zeros((4, 6), bool),
                     resolution_m=0.5, origin=Pose2D(-1.0, 2.0, 0.0))
    rows, cols = m.world_to_cell(np.array([-1.0, -0.76, 1.99, -1.01, 2.0]),
                                 np.array([2.0, 2.49, 3.99, 2.0, 4.0]))
    np.testing.assert_array_equal(rows, [0, 0, 3, 0, 4])
    np.testing.assert_array_equal(cols, [0, 0, 5, -1, 6])
    np.testing.assert_array_equal(m.in_bounds(rows, cols), [True, True, True, False, False])
    x, y = m.cell_to_world(3, 5)
    assert (float(x), float(y)) == (1.75, 3.75)


def test_origin_with_yaw_rotates_the_grid() -> None:
    # origin yaw +90 deg: the grid's column axis points along world +y, its row axis along
    # world -x. Cell (row 1, col 2) with 0.5 m cells spans u in [1.0, 1.5], v in [0.5, 1.0],
    # i.e. world x = 1 - v in [0.0, 0.5], y = 2 + u in [3.0, 3.5].
    occ = np.zeros((2, 3), bool)
    occ[1, 2] = True
    m = OccupancyMap(occupied=occ, unknown=np.zeros_like(occ), resolution_m=0.5,
                     origin=Pose2D(1.0, 2.0, math.pi / 2))
    rows, cols = m.world_to_cell(0.25, 3.25)
    assert (int(rows), int(cols)) == (1, 2)
    got = m.is_occupied_at(np.array([0.25, 0.1, 0.45, 0.75, 0.25, 1.5]),
                           np.array([3.25, 3.1, 3.45, 3.25, 2.25, 3.25]))
    np.testing.assert_array_equal(got, [True, True, True, False, False, False])
    x, y = m.cell_to_world(1, 2)
    assert float(x) == pytest.approx(0.25, abs=1e-12)
    assert float(y) == pytest.approx(3.25, abs=1e-12)


def test_is_occupied_outside_is_false() -> None:
    m = OccupancyMap(occupied=np.ones((2, 2), bool), unknown=np.zeros((2, 2), bool),
                     resolution_m=1.0, origin=Pose2D(0.0, 0.0, 0.0))
    np.testing.assert_array_equal(m.is_occupied_at([-0.5, 0.5, 2.5, 1.5], [0.5, 0.5, 0.5, -3.0]),
                                  [False, True, False, False])


def test_yaml_origin_yaw_is_loaded(tmp_path: Path) -> None:
    write_pgm(tmp_path / "map.pgm", [TOP, BOTTOM])
    m = load_map(write_yaml(tmp_path / "map.yaml", origin="[-1.5, 2.25, 0.5]"))
    assert m.origin == Pose2D(-1.5, 2.25, 0.5)


def test_save_load_round_trip(tmp_path: Path) -> None:
    rng = np.random.default_rng(3)
    kind = rng.integers(0, 3, size=(37, 53))
    m = OccupancyMap(occupied=kind == 1, unknown=kind == 2, resolution_m=0.05,
                     origin=Pose2D(-1.25, 3.1, 0.3))
    pgm = save_map(m, tmp_path / "room.yaml")
    assert pgm == tmp_path / "room.pgm"
    back = load_map(tmp_path / "room.yaml")
    assert back == m
    assert back.origin == m.origin and back.resolution_m == 0.05
    data = pgm.read_bytes()
    assert data.startswith(b"P5\n")
    # Last bytes are the image's bottom row, i.e. grid row 0, left to right.
    expected_row0 = np.where(kind[0] == 1, 0, np.where(kind[0] == 2, 205, 254))
    np.testing.assert_array_equal(np.frombuffer(data[-53:], np.uint8), expected_row0)
    assert set(np.unique(np.frombuffer(data[-37 * 53:], np.uint8))) == {0, 205, 254}


def test_save_map_writes_map_server_yaml(tmp_path: Path) -> None:
    import yaml

    m = OccupancyMap(occupied=np.eye(3, dtype=bool), unknown=np.zeros((3, 3), bool),
                     resolution_m=0.1, origin=Pose2D(1e-5, -2.0, 0.0))
    save_map(m, tmp_path / "a.yaml", comment="hello")
    text = (tmp_path / "a.yaml").read_text()
    assert text.startswith("# hello\n")
    data = yaml.safe_load(text)
    assert data == {"image": "a.pgm", "resolution": 0.1, "origin": [1e-5, -2.0, 0.0],
                    "negate": 0, "occupied_thresh": 0.65, "free_thresh": 0.196,
                    "mode": "trinary"}
    assert load_map(tmp_path / "a.yaml") == m


def test_equality_looks_at_grid_resolution_and_origin() -> None:
    occ = np.zeros((2, 2), bool)
    a = OccupancyMap(occ, occ, 0.1, Pose2D(0, 0, 0))
    assert a == OccupancyMap(occ, occ, 0.1, Pose2D(0, 0, 0), source=Path("x.yaml"))
    assert a != OccupancyMap(occ, occ, 0.2, Pose2D(0, 0, 0))
    assert a != OccupancyMap(occ, occ, 0.1, Pose2D(0, 0, 0.1))
    assert a != OccupancyMap(np.eye(2, dtype=bool), occ, 0.1, Pose2D(0, 0, 0))
    assert a != OccupancyMap(occ, np.eye(2, dtype=bool), 0.1, Pose2D(0, 0, 0))


def test_map_arrays_are_read_only_copies() -> None:
    occ = np.zeros((2, 2), bool)
    m = OccupancyMap(occ, np.zeros((2, 2), bool), 0.1, Pose2D(0, 0, 0))
    occ[0, 0] = True
    assert not m.occupied[0, 0]
    with pytest.raises(ValueError):
        m.occupied[0, 0] = True


@pytest.mark.parametrize(
    ("kwargs", "words"),
    [
        ({"occupied": np.zeros((2, 2), bool), "unknown": np.zeros((2, 3), bool)}, "shape"),
        ({"occupied": np.zeros(4, bool), "unknown": np.zeros(4, bool)}, "2-D"),
        ({"occupied": np.eye(2, dtype=bool), "unknown": np.eye(2, dtype=bool)}, "both"),
        ({"resolution_m": 0.0}, "resolution_m"),
        ({"resolution_m": float("nan")}, "resolution_m"),
        ({"origin": (0.0, 0.0, 0.0)}, "Pose2D"),
    ],
)
def test_occupancy_map_validation(kwargs: dict[str, object], words: str) -> None:
    args: dict[str, object] = {"occupied": np.zeros((2, 2), bool),
                               "unknown": np.zeros((2, 2), bool),
                               "resolution_m": 0.1, "origin": Pose2D(0, 0, 0)}
    args.update(kwargs)
    with pytest.raises(MapError, match=words):
        OccupancyMap(**args)  # type: ignore[arg-type]


# --------------------------------------------------------------------------- errors


@pytest.mark.parametrize(
    ("overrides", "key", "expected"),
    [
        ({"image": _DROP}, "image", "missing key"),
        ({"resolution": _DROP}, "resolution", "missing key"),
        ({"origin": _DROP}, "origin", "missing key"),
        ({"negate": _DROP}, "negate", "missing key"),
        ({"occupied_thresh": _DROP}, "occupied_thresh", "missing key"),
        ({"free_thresh": _DROP}, "free_thresh", "missing key"),
        ({"image": 5}, "image", "image file name"),
        ({"image": "''"}, "image", "image file name"),
        ({"resolution": "fine"}, "resolution", "number > 0"),
        ({"resolution": 0}, "resolution", "number > 0"),
        ({"resolution": -0.05}, "resolution", "number > 0"),
        ({"resolution": "true"}, "resolution", "number > 0"),
        ({"origin": "[0.0, 0.0]"}, "origin", "three numbers"),
        ({"origin": "[0.0, a, 0.0]"}, "origin", "three numbers"),
        ({"origin": "0.0"}, "origin", "three numbers"),
        ({"negate": 2}, "negate", "0 or 1"),
        ({"negate": "yes please"}, "negate", "0 or 1"),
        ({"occupied_thresh": 1.5}, "occupied_thresh", "in [0, 1]"),
        ({"free_thresh": -0.1}, "free_thresh", "in [0, 1]"),
        ({"free_thresh": "low"}, "free_thresh", "in [0, 1]"),
        ({"free_thresh": 0.7}, "free_thresh", "free_thresh <= occupied_thresh"),
        ({"mode": "trinery"}, "mode", "did you mean 'trinary'"),
        ({"mode": 3}, "mode", "one of trinary, scale, raw"),
    ],
)
def test_bad_yaml_values_name_file_and_key(tmp_path: Path, overrides: dict[str, object],
                                           key: str, expected: str) -> None:
    write_pgm(tmp_path / "map.pgm", [TOP, BOTTOM])
    path = write_yaml(tmp_path / "bad.yaml", **overrides)
    with pytest.raises(MapError) as info:
        load_map(path)
    msg = str(info.value)
    assert str(path) in msg
    assert repr(key) in msg
    assert expected in msg


def test_missing_yaml_file(tmp_path: Path) -> None:
    with pytest.raises(MapError, match="nope.yaml: cannot read"):
        load_map(tmp_path / "nope.yaml")


def test_malformed_yaml_gives_line(tmp_path: Path) -> None:
    path = tmp_path / "bad.yaml"
    path.write_text("image: map.pgm\nresolution: [0.05\n")
    with pytest.raises(MapError, match=r"bad.yaml: malformed YAML at line \d"):
        load_map(path)


def test_yaml_not_a_mapping(tmp_path: Path) -> None:
    path = tmp_path / "bad.yaml"
    path.write_text("- image\n- resolution\n")
    with pytest.raises(MapError, match="bad.yaml: expected a mapping"):
        load_map(path)


def _image_error(tmp_path: Path, image: str) -> str:
    path = write_yaml(tmp_path / "map.yaml", image=image)
    with pytest.raises(MapError) as info:
        load_map(path)
    msg = str(info.value)
    assert str(path) in msg and "'image'" in msg and image in msg
    return msg


def test_image_missing(tmp_path: Path) -> None:
    assert "cannot read image" in _image_error(tmp_path, "absent.pgm")


def test_image_is_a_folder(tmp_path: Path) -> None:
    (tmp_path / "folder.pgm").mkdir()
    assert "cannot read image" in _image_error(tmp_path, "folder.pgm")


def test_image_unsupported_format(tmp_path: Path) -> None:
    (tmp_path / "map.bmp").write_bytes(b"BM\x00\x00 not a map")
    assert "unsupported image format" in _image_error(tmp_path, "map.bmp")


def test_pgm_truncated_raster(tmp_path: Path) -> None:
    (tmp_path / "map.pgm").write_bytes(b"P5\n4 2\n255\n" + bytes(7))
    msg = _image_error(tmp_path, "map.pgm")
    assert "truncated" in msg and "expected 8 bytes" in msg and "found 7" in msg


def test_pgm_truncated_header(tmp_path: Path) -> None:
    (tmp_path / "map.pgm").write_bytes(b"P5\n4 2\n")
    assert "truncated PGM header" in _image_error(tmp_path, "map.pgm")


def test_pgm_bad_header_and_value(tmp_path: Path) -> None:
    (tmp_path / "map.pgm").write_bytes(b"P5\n4 x\n255\n" + bytes(8))
    assert "must be integers" in _image_error(tmp_path, "map.pgm")
    write_pgm(tmp_path / "big.pgm", [[0, 12]], maxval=10, ascii_=True)
    assert "exceeds maxval" in _image_error(tmp_path, "big.pgm")


def test_p2_truncated(tmp_path: Path) -> None:
    (tmp_path / "map.pgm").write_bytes(b"P2\n3 1\n255\n0 254\n")
    assert "expected 3 pixel values" in _image_error(tmp_path, "map.pgm")


def test_png_truncated_and_corrupt(tmp_path: Path) -> None:
    good = write_png(tmp_path / "good.png", np.array([TOP, BOTTOM]), 0, [4]).read_bytes()
    (tmp_path / "cut.png").write_bytes(good[:-20])
    assert "truncated PNG" in _image_error(tmp_path, "cut.png")
    bad = bytearray(good)
    bad[30] ^= 0xFF  # inside IHDR
    (tmp_path / "crc.png").write_bytes(bytes(bad))
    assert "bad CRC" in _image_error(tmp_path, "crc.png")


def test_png_short_image_data(tmp_path: Path) -> None:
    def chunk(kind: bytes, body: bytes) -> bytes:
        return struct.pack(">I", len(body)) + kind + body + struct.pack(
            ">I", zlib.crc32(kind + body))

    data = (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", 4, 2, 8, 0, 0, 0, 0))
            + chunk(b"IDAT", zlib.compress(bytes(6))) + chunk(b"IEND", b""))
    (tmp_path / "short.png").write_bytes(data)
    assert "expected 10 bytes of image data, found 6" in _image_error(tmp_path, "short.png")


# --------------------------------------------------------------------------- shipped maps


def test_shipped_map_names() -> None:
    assert shipped_map_names() == SHIPPED


@pytest.mark.parametrize("alias", ["t_junction", "t-junction", "T-Junction", "t_junction.yaml",
                                   " t_junction "])
def test_shipped_map_aliases(alias: str) -> None:
    path = shipped_map(alias)
    assert path.name == "t_junction.yaml" and path.is_file()


def test_shipped_map_unknown_suggests() -> None:
    with pytest.raises(MapError) as info:
        shipped_map("t_juncton")
    msg = str(info.value)
    assert "did you mean 't_junction'" in msg
    for name in SHIPPED:
        assert name in msg
    assert isinstance(info.value, ValueError)


@pytest.mark.parametrize("name", SHIPPED)
def test_shipped_maps_load_with_free_interior(name: str) -> None:
    m = load_map(shipped_map(name))
    assert m.resolution_m == 0.05
    assert m.occupied.any() and m.free.any()
    # The cells next to the image border are outside the outer walls.
    assert m.unknown[0].all() and m.unknown[-1].all()
    assert m.unknown[:, 0].all() and m.unknown[:, -1].all()


def test_shipped_maps_are_up_to_date(tmp_path: Path) -> None:
    build_maps.build_all(tmp_path)
    for name in SHIPPED:
        for ext in (".yaml", ".pgm"):
            shipped = shipped_map(name).with_suffix(ext).read_bytes()
            assert (tmp_path / f"{name}{ext}").read_bytes() == shipped, f"{name}{ext} is stale"


# Points on both sides of the wall faces quoted in worlds/README.md.
GEOMETRY = {
    "open_hall": [((0.0, 0.0), "free"), ((9.99, 0.0), "free"), ((10.01, 0.0), "occ"),
                  ((-10.19, 5.0), "occ"), ((-10.21, 5.0), "unknown"), ((0.0, -10.01), "occ")],
    "straight_wall": [((1.99, 0.0), "free"), ((2.01, 0.0), "occ"), ((2.19, 7.99), "occ"),
                      ((2.21, 0.0), "free"), ((2.1, 8.01), "free"), ((2.1, -8.01), "free"),
                      ((10.1, 0.0), "occ")],
    "t_junction": [((0.5, 0.99), "free"), ((0.5, 1.01), "occ"), ((0.5, -1.01), "occ"),
                   ((1.99, 1.1), "occ"), ((2.01, 1.1), "free"), ((3.99, 0.0), "free"),
                   ((4.01, 0.0), "occ"), ((3.0, 6.99), "free"), ((3.0, 7.01), "occ"),
                   ((3.0, -7.01), "occ"), ((-5.99, 0.0), "free"), ((-6.01, 0.0), "occ"),
                   ((0.0, 1.3), "unknown")],
    "crossroads": [((0.0, 0.0), "free"), ((-6.99, 0.0), "free"), ((-7.01, 0.0), "occ"),
                   ((0.0, 6.99), "free"), ((0.0, 7.01), "occ"), ((-1.5, 1.01), "occ"),
                   ((-0.99, 1.5), "free"), ((-1.01, 1.5), "occ"), ((-3.0, 3.0), "unknown")],
    "doorway": [((1.99, 0.0), "free"), ((2.1, 0.44), "free"), ((2.1, 0.46), "occ"),
                ((2.1, -0.46), "occ"), ((2.1, 2.0), "occ"), ((2.21, 2.0), "free"),
                ((8.19, 0.0), "free"), ((8.21, 0.0), "occ"), ((-3.99, 2.99), "free"),
                ((-4.01, 0.0), "occ"), ((0.0, 3.01), "occ")],
    "lab": [((3.0, 2.5), "free"), ((5.99, 2.5), "free"), ((6.1, 2.5), "free"),
            ((6.1, 1.74), "occ"), ((6.1, 3.26), "occ"), ((6.1, 0.0), "occ"),
            ((1.0, 4.5), "occ"), ((1.61, 4.5), "free"), ((3.5, 0.79), "occ"),
            ((3.5, 0.81), "free"), ((10.2, 4.5), "occ"), ((14.2, 0.5), "occ"),
            ((10.2, 3.0), "free"), ((18.19, 0.0), "free"), ((18.21, 0.0), "occ"),
            ((7.0, -1.49), "free"), ((7.0, 6.49), "free"), ((5.0, 5.5), "unknown")],
    "corridor_obstacles": [((1.0, 0.0), "free"), ((1.0, 1.49), "free"), ((1.0, 1.51), "occ"),
                           ((1.0, -1.51), "occ"), ((3.99, 0.5), "free"), ((4.01, 0.5), "occ"),
                           ((4.3, 0.09), "free"), ((4.3, 0.11), "occ"), ((8.3, -0.11), "occ"),
                           ((8.3, -0.09), "free"), ((12.3, 0.11), "occ"), ((15.99, 0.0), "free"),
                           ((16.01, 0.0), "occ")],
    "corridor": [((0.01, 0.0), "free"), ((-0.01, 0.0), "occ"), ((19.99, 0.0), "free"),
                 ((20.01, 0.0), "occ"), ((8.0, 0.99), "free"), ((8.0, 1.01), "occ"),
                 ((8.0, -0.99), "free"), ((8.0, -1.01), "occ"), ((8.0, 1.21), "unknown")],
    "corridor_end": [((1.0, 0.0), "free"), ((7.99, 0.0), "free"), ((8.01, 0.0), "occ"),
                     ((4.0, 0.89), "free"), ((4.0, 0.91), "occ"), ((4.0, -0.91), "occ"),
                     ((0.01, 0.0), "free"), ((-0.01, 0.0), "occ"), ((4.0, 1.11), "unknown")],
    "doorway_80": [((2.1, 0.39), "free"), ((2.1, 0.41), "occ"), ((2.1, -0.39), "free"),
                   ((2.1, -0.41), "occ"), ((1.99, 1.0), "free"), ((2.21, 1.0), "free")],
    "narrow_corridor": [((3.0, 0.49), "free"), ((3.0, 0.51), "occ"), ((3.0, -0.51), "occ"),
                        ((-0.01, 1.0), "free"), ((0.01, 0.6), "occ"), ((6.01, 1.0), "free"),
                        ((9.99, 0.0), "free"), ((10.01, 0.0), "occ")],
    "bathroom": [((0.1, 0.01), "free"), ((0.1, -0.01), "occ"), ((0.1, 0.79), "free"),
                 ((0.1, 0.81), "occ"), ((1.0, -0.5), "free"), ((2.01, -0.61), "occ"),
                 ((1.99, -0.8), "free"), ((1.71, 0.71), "occ"), ((1.69, 0.71), "free"),
                 ((0.69, -0.61), "occ"), ((0.71, -0.8), "free"), ((2.61, 0.0), "occ")],
    "kitchen": [((2.0, 0.59), "free"), ((2.0, 0.61), "occ"), ((2.0, -0.61), "occ"),
                ((0.1, 0.44), "free"), ((0.1, 0.46), "occ"), ((3.79, 0.0), "free"),
                ((3.81, 0.0), "occ")],
    "office": [((2.0, -0.14), "free"), ((2.0, -0.16), "occ"), ((1.8, 0.84), "free"),
               ((1.8, 0.86), "occ"), ((2.1, 1.0), "free"), ((0.1, 0.44), "free"),
               ((0.1, 0.46), "occ"), ((4.19, 0.0), "free"), ((4.21, 0.0), "occ")],
    "pillar": [((0.0, 0.0), "free"), ((3.99, 0.0), "free"), ((4.01, 0.0), "occ"),
               ((4.29, 0.14), "occ"), ((4.31, 0.0), "free"), ((4.15, 0.16), "free"),
               ((4.15, -0.16), "free"), ((11.99, 0.0), "free"), ((12.01, 0.0), "occ"),
               ((-2.01, 0.0), "occ"), ((0.0, 5.01), "occ")],
}


@pytest.mark.parametrize("name", SHIPPED)
def test_shipped_map_geometry(name: str) -> None:
    m = load_map(shipped_map(name))
    for (x, y), kind in GEOMETRY[name]:
        rows, cols = m.world_to_cell(x, y)
        assert bool(m.in_bounds(rows, cols)), (x, y)
        got = ("occ" if m.occupied[rows, cols] else
               "unknown" if m.unknown[rows, cols] else "free")
        assert got == kind, f"{name} at ({x}, {y}): {got}, expected {kind}"


def test_open_hall_is_centred() -> None:
    m = load_map(shipped_map("open_hall"))
    centre_x = m.origin.x_m + m.width_m / 2
    centre_y = m.origin.y_m + m.height_m / 2
    assert (centre_x, centre_y) == (pytest.approx(0.0, abs=1e-9), pytest.approx(0.0, abs=1e-9))


@pytest.mark.parametrize("yaw", [0.0, 0.7])
def test_any_occupied_near_is_false_only_when_every_point_within_the_radius_is_free(
        yaw: float) -> None:
    rng = np.random.default_rng(5)
    occupied = rng.random((40, 30)) < 0.01
    occ = OccupancyMap(occupied, np.zeros_like(occupied), 0.05, Pose2D(-0.4, 0.3, yaw))
    near_any = 0
    for _ in range(400):
        x, y = rng.uniform(-1.5, 1.5, size=2)
        radius = float(rng.uniform(0.0, 0.3))
        # Dense points of the disc (boundary included): none may be in an occupied cell when
        # the quick test says no.
        r = radius * np.sqrt(np.linspace(0.0, 1.0, 25))[:, None]
        a = np.linspace(0.0, 2 * math.pi, 72)[None, :]
        hit = occ.is_occupied_at(x + r * np.cos(a), y + r * np.sin(a)).any()
        quick = occ.any_occupied_near(x, y, radius)
        assert quick or not hit
        near_any += quick
    assert 0 < near_any < 400  # both answers occur


def test_any_occupied_near_sees_a_cell_at_the_edge_of_the_radius() -> None:
    occupied = np.zeros((10, 10), dtype=bool)
    occupied[5, 8] = True  # spans x 0.40..0.45 m
    occ = OccupancyMap(occupied, np.zeros_like(occupied), 0.05, Pose2D(0.0, 0.0, 0.0))
    assert occ.any_occupied_near(0.10, 0.275, 0.30)  # reaches x = 0.40 exactly
    assert not occ.any_occupied_near(0.10, 0.275, 0.19)  # a cell short, beyond the margin
