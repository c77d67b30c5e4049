import io as _io
import struct
import zlib
from pathlib import Path

import numpy as np
import pytest

from hpf_jax.io import MapFormatError, OccupancyMap, load_map, read_pgm, read_png, save_png
from hpf_jax.io.images import decode_png, encode_png

SHARED = Path(__file__).resolve().parents[1].parent / "shared" / "maps"


def pattern(h=13, w=19, seed=0):
    rng = np.random.default_rng(seed)
    g = rng.random((h, w)) < 0.4
    g[0, 0] = False
    return g


# -- Pillow as an independent encoder -----------------------------------------

@pytest.mark.parametrize("mode", ["1", "L", "LA", "RGB", "RGBA", "P", "I;16"])
def test_png_pillow_modes(tmp_path, mode):
    Image = pytest.importorskip("PIL.Image")
    rng = np.random.default_rng(1)
    grey = rng.integers(0, 256, size=(23, 37)).astype(np.uint8)
    base = Image.fromarray(grey, "L")
    if mode == "1":
        img = base.point(lambda v: 255 if v >= 128 else 0).convert("1")
    elif mode == "I;16":
        img = Image.fromarray((grey.astype("<u2") * 257))
        assert img.mode == "I;16"
    elif mode == "P":
        rgb = np.stack([grey, 255 - grey, (grey // 2)], axis=2).astype(np.uint8)
        img = Image.fromarray(rgb, "RGB").quantize(colors=50)
    elif mode in ("RGB", "RGBA"):
        rgb = np.stack([grey, 255 - grey, grey // 3], axis=2).astype(np.uint8)
        img = Image.fromarray(rgb, "RGB").convert(mode)
    else:
        img = base.convert(mode)
    p = tmp_path / f"m_{mode.replace(';', '')}.png"
    img.save(p)
    if mode == "I;16":
        ref = grey / 255.0
    else:
        ref = np.asarray(img.convert("L"), dtype=np.float64) / 255.0
    data = p.read_bytes()
    samples, info = decode_png(data, p)
    got = samples.astype(float) / info["maxval"]
    if info["channels"] in ("grey", "grey_alpha"):
        got = got[:, :, 0]
    else:
        got = got[:, :, :3] @ np.array([0.299, 0.587, 0.114])
    assert got.shape == ref.shape
    assert np.abs(got - ref).max() <= 1.0 / 255 + 1e-9  # Pillow rounds to 8 bits
    m = read_png(p, threshold=0.5)
    assert isinstance(m, OccupancyMap)
    far = np.abs(ref - 0.5) > 2 / 255  # away from the threshold: must agree
    assert np.array_equal(m.grid[far], (ref < 0.5)[far])


@pytest.mark.parametrize("bits", [1, 2, 4])
def test_png_pillow_low_bit_palette(tmp_path, bits):
    Image = pytest.importorskip("PIL.Image")
    n = 1 << bits
    rng = np.random.default_rng(bits)
    idx = rng.integers(0, n, size=(9, 21)).astype(np.uint8)
    img = Image.fromarray(idx, "P")
    pal = []
    for k in range(n):
        v = int(round(255 * k / (n - 1)))
        pal += [v, v, v]
    img.putpalette(pal)
    p = tmp_path / f"p{bits}.png"
    img.save(p, bits=bits)
    samples, info = decode_png(p.read_bytes(), p)
    assert np.array_equal(samples[:, :, 0], np.asarray(img.convert("L")))


@pytest.mark.parametrize("optimize", [False, True])
def test_png_pillow_filters_large(tmp_path, optimize):
    # Pillow's adaptive filtering uses all five filter types on a natural image
    Image = pytest.importorskip("PIL.Image")
    yy, xx = np.mgrid[:64, :80]
    rgb = np.stack([(xx * 3) % 256, (yy * 5 + xx) % 256, (xx * yy) % 256], 2).astype(np.uint8)
    img = Image.fromarray(rgb, "RGB")
    p = tmp_path / "f.png"
    img.save(p, optimize=optimize)
    samples, _ = decode_png(p.read_bytes(), p)
    assert np.array_equal(samples, rgb)


# -- own encoder: all filter types, bit depths ---------------------------------

def _chunk(t, d):
    return struct.pack(">I", len(d)) + t + d + struct.pack(">I", zlib.crc32(t + d) & 0xFFFFFFFF)


def _filter_rows(rows, bpp, ftype):
    out = []
    prev = np.zeros(rows.shape[1], np.int64)
    for r in rows.astype(np.int64):
        left = np.concatenate([np.zeros(bpp, np.int64), r[:-bpp]])
        upleft = np.concatenate([np.zeros(bpp, np.int64), prev[:-bpp]])
        if ftype == 0:
            f = r
        elif ftype == 1:
            f = r - left
        elif ftype == 2:
            f = r - prev
        elif ftype == 3:
            f = r - (left + prev) // 2
        else:
            p = left + prev - upleft
            pa, pb, pc = abs(p - left), abs(p - prev), abs(p - upleft)
            pred = np.where((pa <= pb) & (pa <= pc), left, np.where(pb <= pc, prev, upleft))
            f = r - pred
        out.append(np.concatenate([[ftype], f % 256]).astype(np.uint8))
        prev = r
    return np.concatenate(out).tobytes()


@pytest.mark.parametrize("ftype", [0, 1, 2, 3, 4])
@pytest.mark.parametrize("depth,ctype,nch", [(8, 0, 1), (16, 0, 1), (8, 2, 3), (8, 6, 4),
                                             (16, 2, 3), (8, 4, 2)])
def test_png_all_filters(tmp_path, ftype, depth, ctype, nch):
    rng = np.random.default_rng(ftype * 7 + depth)
    h, w = 7, 11
    top = (1 << depth) - 1
    samples = rng.integers(0, top + 1, size=(h, w, nch))
    if depth == 16:
        rows = samples.astype(">u2").view(np.uint8).reshape(h, -1)
    else:
        rows = samples.astype(np.uint8).reshape(h, -1)
    bpp = nch * depth // 8
    data = (b"\x89PNG\r\n\x1a\n" + _chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, depth, ctype, 0, 0, 0))
            + _chunk(b"IDAT", zlib.compress(_filter_rows(rows, bpp, ftype))) + _chunk(b"IEND", b""))
    got, info = decode_png(data, "x.png")
    assert np.array_equal(got.astype(np.int64), samples)


@pytest.mark.parametrize("depth", [1, 2, 4, 8, 16])
def test_encode_png_grey_depths(tmp_path, depth):
    rng = np.random.default_rng(depth)
    a = rng.integers(0, 1 << depth, size=(5, 13))
    got, info = decode_png(encode_png(a, depth))
    assert info["bit_depth"] == depth
    assert np.array_equal(got[:, :, 0].astype(np.int64), a)


@pytest.mark.parametrize("bit_depth", [1, 8])
def test_save_png_round_trip(tmp_path, bit_depth):
    g = pattern(31, 45)
    p = save_png(g, tmp_path / "rt.png", bit_depth=bit_depth)
    m = load_map(p)
    assert np.array_equal(m.grid, g)
    m2 = load_map(save_png(m, tmp_path / "rt2.png", bit_depth=bit_depth))
    assert np.array_equal(m2.grid, g)


def test_save_png_read_by_pillow(tmp_path):
    Image = pytest.importorskip("PIL.Image")
    g = pattern(17, 29)
    save_png(g, tmp_path / "a.png")
    arr = np.asarray(Image.open(tmp_path / "a.png").convert("L"))
    assert np.array_equal(arr == 0, g)


def test_invert_and_threshold(tmp_path):
    a = np.array([[0, 100, 200, 255]], dtype=np.uint8)
    p = tmp_path / "g.png"
    p.write_bytes(encode_png(np.vstack([a, a]), 8))
    assert load_map(p).grid[0].tolist() == [True, True, False, False]
    assert load_map(p, invert=True).grid[0].tolist() == [False, False, True, True]
    assert load_map(p, threshold=0.9).grid[0].tolist() == [True, True, True, False]


# -- PGM ------------------------------------------------------------------------

def test_pgm_p2_with_comments(tmp_path):
    p = tmp_path / "a.pgm"
    p.write_text("P2\n# a comment\n4 2 # inline\n# more\n15\n0 15 7 8\n15 15 # x\n 0 15\n")
    m = read_pgm(p)
    assert m.grid.tolist() == [[True, False, True, False], [False, False, True, False]]
    assert np.array_equal(load_map(p).grid, m.grid)


@pytest.mark.parametrize("maxval", [255, 1000, 65535])
def test_pgm_p5(tmp_path, maxval):
    rng = np.random.default_rng(maxval)
    v = rng.integers(0, maxval + 1, size=(6, 9))
    dt = np.uint8 if maxval < 256 else np.dtype(">u2")
    p = tmp_path / "b.pgm"
    p.write_bytes(f"P5\n# c\n9 6\n{maxval}\n".encode() + v.astype(dt).tobytes())
    m = load_map(p)
    assert np.array_equal(m.grid, v / maxval < 0.5)


def test_pgm_by_magic_without_extension(tmp_path):
    p = tmp_path / "noext"
    p.write_bytes(b"P5 3 1 255\n" + bytes([0, 255, 0]))
    assert load_map(p).grid.tolist() == [[True, False, True]]


# -- real maps ---------------------------------------------------------------------

def _shared(sub):
    if not SHARED.is_dir():
        pytest.skip(f"real maps folder {SHARED} is absent (a fresh clone has no ../shared/maps)")
    p = SHARED / sub
    if not p.exists():
        pytest.skip(f"{p} is absent")
    return p


def test_real_authors_room1():
    m = load_map(_shared("authors/room1_330x270.png"))
    assert m.shape == (270, 330)
    assert m.free_cells == 79496


def test_real_authors_room1_matches_pillow():
    Image = pytest.importorskip("PIL.Image")
    p = _shared("authors/room1_330x270.png")
    ref = np.asarray(Image.open(p).convert("L")) < 128
    assert np.array_equal(load_map(p).grid, ref)


def test_real_willow_pgm_as_image():
    m = load_map(_shared("ros/willow-full.pgm"))
    assert m.shape == (526, 584)
    # image semantics: grey 205 (unknown) is light, so free
    assert m.free_cells == 295501
