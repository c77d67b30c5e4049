import struct
import zlib
from pathlib import Path

import numpy as np
import pytest

from hpf_jax.io import MapFormatError, load_map, load_scenarios, save_png


def expect(path, match=None, fn=load_map, **kw):
    with pytest.raises(MapFormatError) as ei:
        fn(path, **kw)
    msg = str(ei.value)
    assert str(path) in msg, msg
    if match:
        assert match in msg, msg
    assert isinstance(ei.value, ValueError)
    return msg


def good_png(tmp_path, name="g.png"):
    g = np.zeros((8, 10), bool)
    g[0] = True
    return save_png(g, tmp_path / name).read_bytes()


def test_missing_file(tmp_path):
    for name in ["nope.png", "nope.map", "nope.yaml", "nope.npy", "nope"]:
        with pytest.raises(FileNotFoundError, match="nope"):
            load_map(tmp_path / name)
    with pytest.raises(FileNotFoundError, match="nope.scen"):
        load_scenarios(tmp_path / "nope.scen")


def test_unknown_format(tmp_path):
    p = tmp_path / "x.bin"
    p.write_bytes(b"\x00\x01garbage")
    expect(p, "unknown map format")
    q = tmp_path / "x.scen"
    q.write_text("version 1\n")
    expect(q, "load_scenarios")


def test_directory(tmp_path):
    d = tmp_path / "dir.png"
    d.mkdir()
    expect(d, "not a regular file")


# -- PNG ------------------------------------------------------------------------------

def test_png_bad_signature(tmp_path):
    p = tmp_path / "b.png"
    p.write_bytes(b"\x89PNX" + good_png(tmp_path)[4:])
    expect(p, "signature")


@pytest.mark.parametrize("cut", [10, 20, 33, 45, -13])
def test_png_truncated(tmp_path, cut):
    p = tmp_path / "t.png"
    p.write_bytes(good_png(tmp_path)[:cut])
    expect(p, "truncated PNG file")


def test_png_end_chunk_cut(tmp_path):
    # the IEND chunk cut inside its type: Pillow reports a broken chunk
    p = tmp_path / "t.png"
    p.write_bytes(good_png(tmp_path)[:-5])
    expect(p, "PNG file: broken PNG file")


def test_png_bad_crc(tmp_path):
    data = bytearray(good_png(tmp_path))
    assert data[37:41] == b"IDAT"
    data[45] ^= 0xFF  # inside the IDAT payload
    p = tmp_path / "c.png"
    p.write_bytes(bytes(data))
    expect(p, "checksum")


def _png(ihdr, idat, extra=b""):
    def chunk(t, d):
        return struct.pack(">I", len(d)) + t + d + struct.pack(">I", zlib.crc32(t + d) & 0xFFFFFFFF)
    return b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + extra + chunk(b"IDAT", idat) + chunk(b"IEND", b"")


def test_png_bad_image_data(tmp_path):
    p = tmp_path / "z.png"
    p.write_bytes(_png(struct.pack(">IIBBBBB", 2, 2, 8, 0, 0, 0, 0), b"not zlib at all"))
    expect(p, "corrupt PNG file")
    p.write_bytes(_png(struct.pack(">IIBBBBB", 2, 2, 8, 0, 0, 0, 0), zlib.compress(b"\x07\0\0\0\0\0")))
    expect(p, "corrupt PNG file")  # filter type 7


def test_png_bad_depth(tmp_path):
    p = tmp_path / "d.png"
    p.write_bytes(_png(struct.pack(">IIBBBBB", 2, 2, 3, 0, 0, 0, 0), zlib.compress(b"\0" * 6)))
    expect(p, "corrupt PNG file")


def test_not_an_image(tmp_path):
    p = tmp_path / "e.png"
    p.write_bytes(b"")
    expect(p, "not an image: the file is empty")
    p.write_text("type octile\nheight 3\n")
    expect(p, "not an image")
    q = tmp_path / "e.jpg"
    q.write_bytes(b"\xff\xd8\xff\xe0" + b"\0" * 20)  # a JPEG start, then nothing
    expect(q, "JPEG file")


def test_unsupported_modes(tmp_path):
    Image = pytest.importorskip("PIL.Image")
    p = tmp_path / "f.tif"
    Image.fromarray(np.array([[0.0, 0.5, 2.0]], np.float32)).save(p)  # mode F, beyond [0, 1]
    expect(p, "unsupported image mode 'F' with values outside")
    Image.new("LAB", (3, 2)).save(p)
    expect(p, "unsupported image mode 'LAB'")


def test_bad_threshold(tmp_path):
    p = save_png(np.zeros((2, 2), bool), tmp_path / "ok.png")
    with pytest.raises(ValueError, match="threshold"):
        load_map(p, threshold=1.5)


def test_png_no_free_cell(tmp_path):
    p = save_png(np.ones((4, 4), bool), tmp_path / "full.png")
    expect(p, "no free cell")
    assert load_map(p, require_free=False).free_cells == 0


# -- PGM ------------------------------------------------------------------------------

def test_pgm_errors(tmp_path):
    p = tmp_path / "a.pgm"
    p.write_bytes(b"P5\n4 4\n255\n" + b"\xff" * 10)
    expect(p, "truncated PGM/PPM file")
    p.write_bytes(b"P5\n4 4\n")
    expect(p, "header")
    p.write_bytes(b"P5\n4 x 255\n")
    expect(p, "corrupt PGM/PPM file")
    p.write_bytes(b"P2\n2 2 255\n1 2 3\n")
    expect(p, "truncated PGM/PPM file")
    p.write_bytes(b"P2\n2 2 10\n1 2 3 11\n")
    expect(p, "too large")
    p.write_bytes(b"P2\n2 1 10\n1 -3\n")
    expect(p, "negative")
    p.write_bytes(b"P5\n1 1 70000\n\0\0")
    expect(p, "maxval")
    p.write_bytes(b"P6\n2 2 255\n" + b"\0" * 12)  # a colour PPM reads; this one is all black
    expect(p, "no free cell")


# -- ROS YAML -------------------------------------------------------------------------

def _ros(tmp_path, body):
    (tmp_path / "m.pgm").write_bytes(b"P5\n2 2\n255\n" + bytes([0, 254, 254, 254]))
    y = tmp_path / "m.yaml"
    y.write_text(body)
    return y


def test_yaml_without_image(tmp_path):
    expect(_ros(tmp_path, "resolution: 0.05\norigin: [0, 0, 0]\n"), "no 'image'")


@pytest.mark.parametrize("extra,what", [
    ("occupied_thresh: 1.5\n", "occupied_thresh must be in [0, 1]"),
    ("free_thresh: -0.1\n", "free_thresh must be in [0, 1]"),
    ("occupied_thresh: 0.3\nfree_thresh: 0.6\n", "must be below occupied_thresh"),
    ("occupied_thresh: abc\n", "must be a number"),
    ("mode: fancy\n", "mode must be"),
    ("negate: 2\n", "negate"),
])
def test_yaml_bad_values(tmp_path, extra, what):
    expect(_ros(tmp_path, "image: m.pgm\nresolution: 0.05\n" + extra), what)


def test_yaml_missing_image_file_and_resolution(tmp_path):
    expect(_ros(tmp_path, "image: other.pgm\nresolution: 0.05\n"), "other.pgm")
    expect(_ros(tmp_path, "image: m.pgm\n"), "resolution")
    expect(_ros(tmp_path, "image: m.pgm\nresolution: 0.1\norigin: [1, 2\n"), "line 3")
    expect(_ros(tmp_path, "image: m.pgm\nresolution: 0.1\norigin: oops\n"), "origin")


def test_yaml_corrupt_image(tmp_path):
    y = _ros(tmp_path, "image: m.pgm\nresolution: 0.05\n")
    (tmp_path / "m.pgm").write_bytes(b"P5\n2 2\n255\n\0")
    with pytest.raises(MapFormatError, match="m.pgm"):
        load_map(y)


def test_yaml_not_text(tmp_path):
    p = tmp_path / "b.yaml"
    p.write_bytes(b"image: \xff\xfe\n")
    expect(p, "not a text file")


# -- Moving AI ------------------------------------------------------------------------

HEADER = "type octile\nheight 3\nwidth 4\nmap\n"


@pytest.mark.parametrize("body,what", [
    (HEADER + "@@@@\n@..@\n", "expected 3 map rows"),
    (HEADER + "@@@@\n@..@\n@@@@\n@@@@\n", "found more"),
    (HEADER + "@@@@\n@..\n@@@@\n", "line 6: expected 4 characters, got 3"),
    (HEADER + "@@@@\n@..@@\n@@@@\n", "line 6: expected 4 characters, got 5"),
    (HEADER + "@@@@\n@.x@\n@@@@\n", "line 6: column 3: unknown map character 'x'"),
    ("type octile\nheight three\nwidth 4\nmap\n", "line 2: bad header"),
    ("type octile\nwidth 4\nmap\n@@@@\n", "no 'height'"),
    ("type octile\nheight 3\nwidth 4\n", "file ends"),
    ("height 3\nwidth 4\nmap\n@@@@\n@..@\n@@@@\n", "no 'type'"),
    ("type octile\nheight 3\nwidth 4\nmapx\n", "bad header"),
    (HEADER + "@@@@\n@@@@\n@@@@\n", "no free cell"),
])
def test_movingai_bad_map(tmp_path, body, what):
    p = tmp_path / "bad.map"
    p.write_text(body)
    expect(p, what)


def test_movingai_non_ascii(tmp_path):
    p = tmp_path / "u.map"
    p.write_text(HEADER + "@@@@\n@.é@\n@@@@\n", encoding="utf-8")
    expect(p, "column 3")
    p.write_bytes(HEADER.encode() + b"@@@@\n@.\xff@\n@@@@\n")
    expect(p, "not a text file")


def _scen_setup(tmp_path, rows):
    (tmp_path / "s.map").write_text(HEADER + "@@@@\n@..@\n@@@@\n")
    p = tmp_path / "s.scen"
    p.write_text("version 1\n" + rows)
    return p


@pytest.mark.parametrize("row,what", [
    ("0\ts.map\t4\t3\t1\t1\t2\n", "line 2: expected 9 fields"),
    ("0\ts.map\t4\t3\t1\tone\t2\t1\t1\n", "line 2: bad scenario row"),
    ("0\ts.map\t4\t3\t1\t1\t9\t1\t1\n", "line 2: goal (x=9, y=1) is outside"),
])
def test_scen_bad_rows(tmp_path, row, what):
    expect(_scen_setup(tmp_path, row), what, fn=load_scenarios)


@pytest.mark.parametrize("row,what", [
    ("0\ts.map\t4\t3\t1\t1\t2\t1\t1\n0\ts.map\t4\t3\t0\t0\t2\t1\t1\n",
     "line 3: start (row 0, col 0) is on an occupied cell"),
    ("0\ts.map\t5\t3\t1\t1\t2\t1\t1\n", "line 2: row declares a 5x3"),
])
def test_scen_against_map(tmp_path, row, what):
    p = _scen_setup(tmp_path, row)
    expect(p, what, fn=load_scenarios, map=tmp_path / "s.map")


def test_scen_bad_version(tmp_path):
    p = tmp_path / "v.scen"
    p.write_text("version 2\n")
    expect(p, "version", fn=load_scenarios)


# -- NumPy --------------------------------------------------------------------------

def test_npy(tmp_path):
    g = np.zeros((3, 4), bool)
    g[0] = True
    np.save(tmp_path / "b.npy", g)
    assert np.array_equal(load_map(tmp_path / "b.npy").grid, g)
    np.save(tmp_path / "i.npy", g.astype(np.int32))
    assert np.array_equal(load_map(tmp_path / "i.npy").grid, g)
    np.save(tmp_path / "f.npy", g.astype(np.float32))
    expect(tmp_path / "f.npy", "dtype float32")
    np.save(tmp_path / "t.npy", np.array([[0, 2], [1, 0]]))
    expect(tmp_path / "t.npy", "only 0 and 1")
    np.save(tmp_path / "3d.npy", np.zeros((2, 2, 2), bool))
    expect(tmp_path / "3d.npy", "2-D")
    data = (tmp_path / "b.npy").read_bytes()
    (tmp_path / "cut.npy").write_bytes(data[:-5])
    expect(tmp_path / "cut.npy", "cannot read")
    (tmp_path / "junk.npy").write_bytes(b"hello")
    expect(tmp_path / "junk.npy", "magic")


def test_save_potential(tmp_path):
    from hpf_jax.io import save_potential
    a = np.linspace(0, 1, 12).reshape(3, 4)
    p = save_potential(a, tmp_path / "pot.npy")
    assert np.array_equal(np.load(p), a)
    q = save_potential(a, tmp_path / "pot_noext")
    assert q.exists() and np.array_equal(np.load(q), a)


@pytest.mark.parametrize("name", ["nope.png", "nope.map", "nope.yaml", "nope.npy", "nope"])
def test_missing_file_is_one_sentence_naming_the_path_once(tmp_path, name):
    p = tmp_path / name
    with pytest.raises(FileNotFoundError) as ei:
        load_map(p)
    assert str(ei.value) == f"map file not found: {p}"
    assert ei.value.errno == 2 and ei.value.filename == str(p)


def test_missing_scenario_file_is_one_sentence(tmp_path):
    p = tmp_path / "nope.scen"
    with pytest.raises(FileNotFoundError) as ei:
        load_scenarios(p)
    assert str(ei.value) == f"scenario file not found: {p}"


def test_missing_file_error_pickles(tmp_path):
    import pickle

    with pytest.raises(FileNotFoundError) as ei:
        load_map(tmp_path / "nope.png")
    back = pickle.loads(pickle.dumps(ei.value))
    assert isinstance(back, FileNotFoundError) and str(back) == str(ei.value)


def test_missing_pairs_file_names_it_once(tmp_path, monkeypatch):
    from hpf_jax.io import project, project_pairs

    monkeypatch.setattr(project, "_root", lambda: tmp_path)
    with pytest.raises(FileNotFoundError) as ei:
        project_pairs("room1")
    assert str(ei.value).count(str(tmp_path / "pairs.json")) == 1


@pytest.mark.parametrize("text", ["", "\n\n", "version 1\n", "version 1.0\n\n  \n"])
def test_scen_without_rows_is_an_error(tmp_path, text):
    p = tmp_path / "e.scen"
    p.write_text(text)
    msg = expect(p, "no scenario rows", fn=load_scenarios)
    assert ("empty" in msg) == (not text.strip())


@pytest.mark.parametrize("save", ["save_npy", "save_png", "save_pgm", "save_potential"])
@pytest.mark.parametrize("as_path", [str, Path])
def test_save_with_the_path_first_says_the_order(tmp_path, save, as_path):
    import hpf_jax.io as io

    g = np.zeros((3, 4), bool)
    target = as_path(tmp_path / "out.x")
    with pytest.raises(TypeError) as ei:
        getattr(io, save)(target, g)
    msg = str(ei.value)
    assert f"hpf_jax.io.{save}(" in msg and "wrong way round" in msg, msg
    assert repr(str(target)) in msg or repr(target) in msg, msg
    assert not (tmp_path / "out.x").exists()
    with pytest.raises(TypeError, match="must be the .*, not a path"):  # two paths
        getattr(io, save)(target, target)


def test_a_threshold_for_a_file_without_grey_levels_is_refused(tmp_path):
    """threshold / invert would change nothing for a .map, .npy or YAML file: refused, naming
    the file and the format, where they were dropped without a word before."""
    from hpf_jax.io import MapFormatError, load_map

    f = tmp_path / "tiny.map"
    f.write_text("type octile\nheight 2\nwidth 3\nmap\n..@\n...\n")
    assert load_map(f).free_cells == 5
    assert load_map(f, unknown="occupied").free_cells == 5  # no unknown cells: nothing to say
    with pytest.raises(MapFormatError, match=r"tiny.map: threshold applies to images only, not to a Moving AI .map"):
        load_map(f, threshold=0.3)
    with pytest.raises(MapFormatError, match=r"invert applies to images only"):
        load_map(f, invert=True)
    with pytest.raises(MapFormatError, match=r"threshold applies to images only, not to a Moving AI .map file"):
        load_map(f, threshold=0)  # 0 is a threshold too


def test_save_npy_takes_0_1_integers_as_the_other_writers_do(tmp_path):
    from hpf_jax.io import load_map, save_npy

    grid = np.array([[1, 0, 0], [0, 0, 1]], np.int32)
    back = load_map(save_npy(grid, tmp_path / "g.npy")).grid
    assert back.dtype == bool and np.array_equal(back, grid.astype(bool))
    with pytest.raises(ValueError, match=r"2-D boolean grid \(or 0/1 integers\), got int32"):
        save_npy(grid * 2, tmp_path / "h.npy")
