import struct
import zlib
from pathlib import Path

import numpy as np
import pytest

from hpf_jax.io import (READERS, OccupancyMap, image_channels, load_map, read_pgm,
                        read_png, save_png)
from hpf_jax.io.formats import MapReader, reader_for
from hpf_jax.io.images import grey_from_channels, image_suffixes

Image = pytest.importorskip("PIL.Image")  # a declared dependency: the image decoder

SHARED = Path(__file__).resolve().parents[1].parent / "shared" / "maps"


def pattern(h=13, w=19, seed=0):
    rng = np.random.default_rng(seed)
    g = rng.random((h, w)) < 0.4
    g[0, 0] = False
    return g


def grey_of(path):
    ch, names = image_channels(path)
    return grey_from_channels(ch, names)


# -- every Pillow mode becomes the grey level Pillow's convert("L") gives -------------

@pytest.mark.parametrize("mode", ["1", "L", "LA", "RGB", "RGBA", "P", "I;16"])
def test_png_pillow_modes(tmp_path, mode):
    rng = np.random.default_rng(1)
    grey = rng.integers(0, 256, size=(23, 37)).astype(np.uint8)
    base = Image.fromarray(grey)
    if mode == "1":
        img = Image.fromarray(grey >= 128)
    elif mode == "I;16":
        img = Image.fromarray((grey.astype("<u2") * 257))
        assert img.mode == "I;16"
    elif mode == "P":
        rgb = np.stack([grey, 255 - grey, (grey // 2)], axis=2).astype(np.uint8)
        img = Image.fromarray(rgb).quantize(colors=50)
    elif mode in ("RGB", "RGBA"):
        rgb = np.stack([grey, 255 - grey, grey // 3], axis=2).astype(np.uint8)
        img = Image.fromarray(rgb).convert(mode)
    else:
        img = base.convert(mode)
    p = tmp_path / f"m_{mode.replace(';', '')}.png"
    img.save(p)
    if mode == "I;16":
        ref = grey / 255.0
    else:
        ref = np.asarray(img.convert("L"), dtype=np.float64) / 255.0
    got = grey_of(p)
    assert got.shape == ref.shape
    assert np.abs(got - ref).max() <= 1.0 / 255 + 1e-9  # Pillow rounds convert("L") to 8 bits
    m = read_png(p, threshold=0.5)
    assert isinstance(m, OccupancyMap)
    far = np.abs(ref - 0.5) > 2 / 255  # away from the threshold: must agree
    assert np.array_equal(m.grid[far], (ref < 0.5)[far])


@pytest.mark.parametrize("fmt,suffix,lossless", [
    ("BMP", ".bmp", True), ("TIFF", ".tif", True), ("TIFF", ".tiff", True), ("GIF", ".gif", True),
    ("PPM", ".ppm", True), ("PPM", ".pgm", True), ("JPEG", ".jpg", False), ("JPEG", ".jpeg", False),
    ("WEBP", ".webp", True), ("PNG", ".png", True),
])
def test_image_formats(tmp_path, fmt, suffix, lossless):
    from PIL import features

    if fmt == "WEBP" and not features.check("webp"):
        pytest.skip("this Pillow has no WebP support")
    g = pattern(21, 34, seed=3)
    grey = np.where(g, 0, 255).astype(np.uint8)
    img = Image.fromarray(grey)
    if suffix == ".ppm":
        img = img.convert("RGB")
    kw = {"lossless": True} if fmt == "WEBP" else {}
    p = tmp_path / f"map{suffix}"
    img.save(p, format=fmt, **kw)
    m = load_map(p)
    assert m.shape == g.shape and m.source == str(p)
    if lossless:
        assert np.array_equal(m.grid, g)
    else:  # JPEG: the grid of what Pillow decodes
        assert np.array_equal(m.grid, np.asarray(Image.open(p).convert("L")) < 128)
        assert np.mean(m.grid == g) > 0.95
    q = tmp_path / "no_suffix"  # found by its first bytes too
    q.write_bytes(p.read_bytes())
    assert np.array_equal(load_map(q).grid, m.grid)


def test_sixteen_bit_tiff_and_pgm(tmp_path):
    v = (np.arange(12).reshape(3, 4) * 6000).astype(np.uint16)
    Image.fromarray(v).save(tmp_path / "a.tif")
    assert np.allclose(grey_of(tmp_path / "a.tif"), v / 65535)
    (tmp_path / "a.pgm").write_bytes(b"P5\n4 3\n65535\n" + v.astype(">u2").tobytes())
    assert np.allclose(grey_of(tmp_path / "a.pgm"), v / 65535)


def test_palette_transparency_ignored_and_alpha_kept(tmp_path):
    idx = np.array([[0, 1], [2, 3]], np.uint8)
    img = Image.fromarray(idx).convert("P")
    img.putpalette([0, 0, 0, 255, 255, 255, 40, 40, 40, 250, 250, 250])
    img.save(tmp_path / "t.png", transparency=1)
    ch, names = image_channels(tmp_path / "t.png")
    assert names == "rgb"
    assert load_map(tmp_path / "t.png").grid.tolist() == [[True, False], [True, False]]
    la = Image.fromarray(np.stack([idx * 80, np.full_like(idx, 7)], axis=2).astype(np.uint8), "LA")
    la.save(tmp_path / "la.png")
    ch, names = image_channels(tmp_path / "la.png")
    assert names == "grey_alpha" and np.allclose(ch[:, :, 1], 7 / 255)


def test_exif_orientation_applied(tmp_path):
    g = np.zeros((3, 5), bool)
    g[0, :2] = True
    exif = Image.Exif()
    exif[0x0112] = 6  # display rotated 90 degrees clockwise
    Image.fromarray(~g).save(tmp_path / "o.png", exif=exif)
    assert np.array_equal(load_map(tmp_path / "o.png").grid, np.rot90(g, -1))


def test_gif_first_frame(tmp_path):
    a = np.full((4, 6), 255, np.uint8)
    a[1, 1] = 0
    frames = [Image.fromarray(a).convert("P"), Image.fromarray(255 - a).convert("P")]
    frames[0].save(tmp_path / "anim.gif", save_all=True, append_images=frames[1:])
    assert load_map(tmp_path / "anim.gif").grid.sum() == 1


@pytest.mark.parametrize("bits", [1, 2, 4])
def test_png_pillow_low_bit_palette(tmp_path, bits):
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
    ch, names = image_channels(p)
    assert names == "rgb"
    assert np.array_equal(np.rint(ch[:, :, 0] * 255), np.asarray(img.convert("L")))


@pytest.mark.parametrize("optimize", [False, True])
def test_png_pillow_filters_large(tmp_path, optimize):
    # Pillow's adaptive filtering uses all five filter types on a natural image
    yy, xx = np.mgrid[:64, :80]
    rgb = np.stack([(xx * 3) % 256, (yy * 5 + xx) % 256, (xx * yy) % 256], 2).astype(np.uint8)
    p = tmp_path / "f.png"
    Image.fromarray(rgb).save(p, optimize=optimize)
    ch, names = image_channels(p)
    assert names == "rgb" and np.array_equal(np.rint(ch * 255), rgb)


# -- hand-made PNGs: every filter type, bit depth, interlacing -----------------------

def _chunk(t, d):
    return struct.pack(">I", len(d)) + t + d + struct.pack(">I", zlib.crc32(t + d) & 0xFFFFFFFF)


def _png_file(w, h, depth, ctype, raw, interlace=0):
    return (b"\x89PNG\r\n\x1a\n" + _chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, depth, ctype, 0, 0, interlace))
            + _chunk(b"IDAT", zlib.compress(raw)) + _chunk(b"IEND", b""))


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
@pytest.mark.parametrize("depth,ctype,nch", [(8, 0, 1), (16, 0, 1), (8, 2, 3), (8, 6, 4), (8, 4, 2)])
def test_png_all_filters(tmp_path, ftype, depth, ctype, nch):
    rng = np.random.default_rng(ftype * 7 + depth)
    h, w = 7, 11
    top = (1 << depth) - 1
    samples = rng.integers(0, top + 1, size=(h, w, nch))
    if depth == 16:
        rows = samples.astype(">u2").view(np.uint8).reshape(h, -1)
    else:
        rows = samples.astype(np.uint8).reshape(h, -1)
    p = tmp_path / "f.png"
    p.write_bytes(_png_file(w, h, depth, ctype, _filter_rows(rows, nch * depth // 8, ftype)))
    ch, _ = image_channels(p)
    assert np.array_equal(np.rint(ch * top).astype(np.int64), samples)


@pytest.mark.parametrize("depth", [1, 2, 4, 8, 16])
def test_png_grey_depths(tmp_path, depth):
    rng = np.random.default_rng(depth)
    h, w = 5, 13
    a = rng.integers(0, 1 << depth, size=(h, w))
    if depth == 16:
        rows = a.astype(">u2").view(np.uint8).reshape(h, 2 * w)
    else:
        bits = ((a[:, :, None] >> np.arange(depth - 1, -1, -1)) & 1).reshape(h, w * depth)
        rows = np.packbits(bits.astype(np.uint8), axis=1)
    raw = np.concatenate([np.zeros((h, 1), np.uint8), rows], axis=1).tobytes()
    p = tmp_path / "g.png"
    p.write_bytes(_png_file(w, h, depth, 0, raw))
    assert np.allclose(grey_of(p), a / ((1 << depth) - 1))


def test_png_interlaced(tmp_path):
    # Adam7 on a 2x2 grey image: pass 1 holds (0, 0), pass 6 (0, 1), pass 7 row 1
    p = tmp_path / "i.png"
    p.write_bytes(_png_file(2, 2, 8, 0, bytes([0, 0, 0, 255, 0, 255, 0]), interlace=1))
    assert load_map(p).grid.tolist() == [[True, False], [False, True]]


@pytest.mark.parametrize("bit_depth", [1, 8])
def test_save_png_round_trip(tmp_path, bit_depth):
    g = pattern(31, 45)
    p = save_png(g, tmp_path / "rt.png", bit_depth=bit_depth)
    m = load_map(p)
    assert np.array_equal(m.grid, g)
    m2 = load_map(save_png(m, tmp_path / "rt2.png", bit_depth=bit_depth))
    assert np.array_equal(m2.grid, g)


def test_save_png_read_by_pillow(tmp_path):
    g = pattern(17, 29)
    save_png(g, tmp_path / "a.png")
    arr = np.asarray(Image.open(tmp_path / "a.png").convert("L"))
    assert np.array_equal(arr == 0, g)


def test_invert_and_threshold(tmp_path):
    a = np.array([[0, 100, 200, 255]], dtype=np.uint8)
    p = tmp_path / "g.png"
    Image.fromarray(np.vstack([a, a])).save(p)
    assert load_map(p).grid[0].tolist() == [True, True, False, False]
    assert load_map(p, invert=True).grid[0].tolist() == [False, False, True, True]
    assert load_map(p, threshold=0.9).grid[0].tolist() == [True, True, True, False]


# -- the reader table -------------------------------------------------------------------

def test_reader_table_by_suffix(tmp_path):
    names = {s: reader_for(tmp_path / f"x{s}").name for s in (".npy", ".map", ".yaml", ".yml")}
    assert names == {".npy": "NumPy .npy", ".map": "Moving AI .map", ".yaml": "ROS map_server YAML",
                     ".yml": "ROS map_server YAML"}
    image = READERS[-1]
    for s in (".png", ".pgm", ".pnm", ".ppm", ".pbm", ".bmp", ".jpg", ".jpeg", ".tif", ".tiff",
              ".gif", ".PNG"):
        assert reader_for(tmp_path / f"x{s}") is image, s
    assert {".png", ".bmp", ".tif", ".gif", ".jpg"} <= image_suffixes()


def test_new_format_is_one_entry(tmp_path, monkeypatch):
    import hpf_jax.io.formats as formats

    def read_dots(path, *, require_free=True):
        rows = Path(path).read_text().split()
        return OccupancyMap(np.array([[ch == "#" for ch in r] for r in rows]), source=str(path))

    entry = MapReader("dots", read_dots, (".dots",), lambda data: data.startswith(b"#."))
    monkeypatch.setattr(formats, "READERS", formats.READERS + (entry,))
    (tmp_path / "a.dots").write_text("#.#\n...\n")
    assert load_map(tmp_path / "a.dots").grid.tolist() == [[True, False, True], [False] * 3]
    (tmp_path / "b").write_text("#..\n")
    assert load_map(tmp_path / "b").grid.tolist() == [[True, False, False]]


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
    p = _shared("authors/room1_330x270.png")
    ref = np.asarray(Image.open(p).convert("L")) < 128
    assert np.array_equal(load_map(p).grid, ref)


def test_real_willow_pgm_as_image():
    from hpf_jax.io import UnknownCellsWarning

    with pytest.warns(UnknownCellsWarning, match="read them as free"):
        m = load_map(_shared("ros/willow-full.pgm"))
    assert m.shape == (526, 584)
    # image semantics: grey 205 (unknown) is light, so free
    assert m.free_cells == 295501


def _without_warnings(fn, *args, **kw):
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        return fn(*args, **kw)


def test_project_maps_load_as_before_without_a_warning():
    """The project's black and white maps: the threshold's grid, and no warning about
    unknown grey (they hold none)."""
    from hpf_jax.io import project_map, project_map_names
    from hpf_jax.io.project import maps_dir

    for name in project_map_names():
        p = maps_dir() / f"{name}.png"
        ref = np.asarray(Image.open(p).convert("L")) < 128
        assert np.array_equal(_without_warnings(load_map, p).grid, ref), name
        assert np.array_equal(_without_warnings(project_map, name).grid, ref), name


def test_real_authors_map_loads_without_a_warning():
    p = _shared("authors/room1_330x270.png")
    assert _without_warnings(load_map, p).free_cells == 79496


def test_grey_images_without_unknown_grey_do_not_warn(tmp_path):
    # every grey level once per row (205 is 1 of 256 pixels), as in an ordinary picture
    a = np.tile(np.arange(256, dtype=np.uint8), (4, 1))
    Image.fromarray(a).save(tmp_path / "ramp.png")
    m = _without_warnings(load_map, tmp_path / "ramp.png")
    assert np.array_equal(m.grid, a < 128)
