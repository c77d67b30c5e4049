from pathlib import Path

import numpy as np
import pytest

from hpf_jax.io import MapFormatError, load_map, read_ros_yaml
from hpf_jax.io.images import image_channels
from hpf_jax.io.ros import parse_map_yaml, ros_occupancy

SHARED = Path(__file__).resolve().parents[1].parent / "shared" / "maps"

# values: 0 (black, occupied), 100, 205 (unknown grey), 254 (free), 255
ROW = [0, 100, 205, 254, 255, 60]


def write_pgm(path, rows):
    a = np.asarray(rows, dtype=np.uint8)
    h, w = a.shape
    path.write_bytes(f"P5\n{w} {h}\n255\n".encode() + a.tobytes())


def write_yaml(tmp_path, body, image="m.pgm", rows=(ROW, ROW)):
    write_pgm(tmp_path / image, rows)
    y = tmp_path / "m.yaml"
    y.write_text(body)
    return y


def test_parse_map_yaml():
    d = parse_map_yaml(
        "# header\nimage: 'my map.pgm'  # trailing\nresolution: 0.050000\n"
        "origin: [-10.0, -10.5, 0.0]\nnegate: 0\nmode: \"scale\"\nflag: true\n"
        "block:\n  - 1\n  - 2.5\nempty:\n")
    assert d == {"image": "my map.pgm", "resolution": 0.05, "origin": [-10.0, -10.5, 0.0],
                 "negate": 0, "mode": "scale", "flag": True, "block": [1, 2.5], "empty": None}
    assert parse_map_yaml("") == {} and parse_map_yaml("# nothing\n") == {}
    with pytest.raises(MapFormatError, match="m.yaml: expected a YAML mapping"):
        parse_map_yaml("- 1\n- 2\n", "m.yaml")
    with pytest.raises(MapFormatError, match="m.yaml: line 2: column 5: invalid YAML: mapping values"):
        parse_map_yaml("image: m.pgm\na: b: c\n", "m.yaml")


def test_yaml_forms_pyyaml_reads(tmp_path):
    # block lists, a quoted file name, YAML 1.1 '5e-2' (text to PyYAML), a document marker
    write_pgm(tmp_path / "my map.pgm", (ROW, ROW))
    y = tmp_path / "m.yaml"
    y.write_text("---\nimage: \"my map.pgm\"\nresolution: 5e-2\norigin:\n  - -1.5\n  - 2\n"
                 "  - 0.0\nnegate: no\nfree_thresh: 0.196\noccupied_thresh: 0.65\n...\n")
    m = load_map(y)
    assert m.resolution == 0.05 and m.origin == (-1.5, 2.0, 0.0)
    assert m.grid[0].tolist() == [True, True, True, False, False, True]


def test_yaml_unsafe_tag_refused(tmp_path):
    y = write_yaml(tmp_path, "image: !!python/object/apply:os.getcwd []\nresolution: 0.1\n")
    with pytest.raises(MapFormatError, match="invalid YAML"):
        load_map(y)


def test_trinary_default(tmp_path):
    y = write_yaml(tmp_path, "image: m.pgm\nresolution: 0.1\norigin: [1.0, 2.0, 0.0]\n"
                             "negate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n")
    m = load_map(y)
    # p = (255 - v)/255: 0->1 occ, 100->0.61 unknown, 205->0.196 unknown, 254 free, 255 free,
    # 60 -> 0.76 occ
    assert m.grid[0].tolist() == [True, True, True, False, False, True]
    assert m.resolution == 0.1 and m.origin == (1.0, 2.0, 0.0)
    assert m.source == str(y)
    mf = load_map(y, unknown="free")
    assert mf.grid[0].tolist() == [True, False, False, False, False, True]


def test_negate(tmp_path):
    y = write_yaml(tmp_path, "image: m.pgm\nresolution: 0.1\norigin: [0, 0, 0]\nnegate: 1\n"
                             "occupied_thresh: 0.65\nfree_thresh: 0.196\n")
    # p = v/255: 0 free, 100 -> 0.39 unknown, 205 -> 0.80 occ, 254/255 occ, 60 -> 0.235 unknown
    assert read_ros_yaml(y, unknown="free").grid[0].tolist() == [False, False, True, True, True, False]
    assert read_ros_yaml(y).grid[0].tolist() == [False, True, True, True, True, True]


def test_scale_mode_same_thresholds(tmp_path):
    y = write_yaml(tmp_path, "image: m.pgm\nresolution: 1\nmode: scale\n"
                             "occupied_thresh: 0.65\nfree_thresh: 0.196\n")
    assert load_map(y).grid[0].tolist() == [True, True, True, False, False, True]


def test_raw_mode(tmp_path):
    rows = [[0, 50, 100, 101, 255, 10]] * 2
    y = write_yaml(tmp_path, "image: m.pgm\nresolution: 1\nmode: raw\n"
                             "occupied_thresh: 0.65\nfree_thresh: 0.196\n", rows=rows)
    # raw: v is occupancy in percent; > 100 unknown
    assert load_map(y, unknown="free").grid[0].tolist() == [False, False, True, False, False, False]
    assert load_map(y).grid[0].tolist() == [False, True, True, True, True, False]


def test_image_relative_to_yaml_folder(tmp_path, monkeypatch):
    sub = tmp_path / "sub"
    sub.mkdir()
    write_yaml(sub, "image: m.pgm\nresolution: 0.5\n")
    monkeypatch.chdir(tmp_path)
    m = load_map(Path("sub") / "m.yaml")
    assert m.shape == (2, 6) and m.origin == (0.0, 0.0, 0.0)


def test_png_image_in_yaml(tmp_path):
    from hpf_jax.io import save_png
    g = np.zeros((3, 4), bool)
    g[1, 1] = True
    save_png(g, tmp_path / "m.png", bit_depth=8)
    y = tmp_path / "m.yaml"
    y.write_text("image: m.png\nresolution: 0.05\norigin: [0.0, 0.0, 0.0]\n")
    assert np.array_equal(load_map(y).grid, g)


def test_pixel_value_is_map_servers_unrounded_mean_with_alpha_in_trinary_mode(tmp_path):
    """map_server's pixel value: the mean of the channels, not rounded (an RGB mean of 205.33 is
    free at free_thresh 0.196, where 205 is not; a 16-bit value keeps its depth), and in
    trinary mode alpha is averaged in (a transparent white pixel is unknown, not free)."""
    Image = pytest.importorskip("PIL.Image")
    body = "image: {}\nresolution: 1\norigin: [0, 0, 0]\n"
    rgb = np.array([[[205, 205, 206], [205, 205, 205], [89, 89, 90], [0, 0, 0]]], np.uint8)
    Image.fromarray(rgb, "RGB").save(tmp_path / "rgb.png")
    (tmp_path / "rgb.yaml").write_text(body.format("rgb.png"))
    # 205.33: free; 205: unknown; 89.33: unknown (p 0.6497); 0: occupied
    m = read_ros_yaml(tmp_path / "rgb.yaml", unknown="free")
    assert m.grid[0].tolist() == [False, False, False, True]
    assert read_ros_yaml(tmp_path / "rgb.yaml").grid[0].tolist() == [False, True, True, True]
    rgba = np.array([[[200, 200, 200, 255], [255, 255, 255, 0], [254, 254, 254, 255], [0, 0, 0, 255]]], np.uint8)
    Image.fromarray(rgba, "RGBA").save(tmp_path / "rgba.png")
    (tmp_path / "rgba.yaml").write_text(body.format("rgba.png"))
    # (200 * 3 + 255) / 4 = 213.75: free; (255 * 3 + 0) / 4 = 191.25: unknown
    assert read_ros_yaml(tmp_path / "rgba.yaml").grid[0].tolist() == [False, True, False, True]
    assert read_ros_yaml(tmp_path / "rgba.yaml", unknown="free").grid[0].tolist() == [False, False, False, True]
    la = np.array([[[254, 255], [254, 0], [0, 255]]], np.uint8)
    Image.fromarray(la, "LA").save(tmp_path / "la.png")
    (tmp_path / "la.yaml").write_text(body.format("la.png"))
    # (254 * 3 + 0) / 4 = 190.5: unknown
    assert read_ros_yaml(tmp_path / "la.yaml").grid[0].tolist() == [False, True, True]
    (tmp_path / "scale.yaml").write_text(body.format("rgba.png") + "mode: scale\n")
    # scale mode leaves alpha out of the mean (200: p 0.216, between the thresholds, unknown);
    # a pixel not fully opaque is unknown (as Nav2)
    assert read_ros_yaml(tmp_path / "scale.yaml").grid[0].tolist() == [True, True, False, True]
    assert read_ros_yaml(tmp_path / "scale.yaml", unknown="free").grid[0].tolist() == [False, False, False, True]
    Image.fromarray(np.array([[52762, 65535, 0]], np.uint16)).save(tmp_path / "g16.png")
    (tmp_path / "g16.yaml").write_text(body.format("g16.png"))
    # p = 1 - 52762 / 65535 = 0.19490 < 0.196: free at 16 bits (8 bits would round it to 205)
    assert read_ros_yaml(tmp_path / "g16.yaml").grid[0].tolist() == [False, False, True]


@pytest.mark.parametrize("suffix", [".bmp", ".jpg", ".tif", ".gif"])
def test_yaml_with_other_image_formats(tmp_path, suffix):
    Image = pytest.importorskip("PIL.Image")
    # 8x8 blocks of 0 (occupied), 254 (free) and 128 (unknown): JPEG keeps them apart
    levels = np.array([[0, 254, 128], [254, 254, 0]], np.uint8)
    img = np.kron(levels, np.ones((8, 8), np.uint8))
    Image.fromarray(img).save(tmp_path / f"m{suffix}")
    y = tmp_path / "m.yaml"
    y.write_text(f"image: m{suffix}\nresolution: 0.05\norigin: [-1.0, -2.0, 0.0]\nnegate: 0\n"
                 "occupied_thresh: 0.65\nfree_thresh: 0.196\n")
    m = load_map(y)
    assert m.shape == img.shape and m.resolution == 0.05 and m.origin == (-1.0, -2.0, 0.0)
    want = np.kron(levels != 254, np.ones((8, 8), bool))
    if suffix == ".jpg":  # lossy: block interiors must agree
        inner = np.kron(np.ones(levels.shape, bool), np.pad(np.ones((6, 6), bool), 1))
        assert np.array_equal(m.grid[inner], want[inner])
    else:
        assert np.array_equal(m.grid, want)
    free = load_map(y, unknown="free")
    assert free.free_cells > m.free_cells


# -- real maps ----------------------------------------------------------------------

def _shared(sub):
    if not SHARED.is_dir():
        pytest.skip(f"real maps folder {SHARED} is absent (a fresh clone has no ../shared/maps)")
    p = SHARED / sub
    if not p.exists():
        pytest.skip(f"{p} is absent")
    return p


def test_real_tb3_sandbox():
    p = _shared("ros/tb3_sandbox.yaml")
    m = load_map(p)
    assert m.shape == (384, 384)
    assert m.resolution == 0.05 and m.origin == (-10.0, -10.0, 0.0)
    assert m.free_cells == 7903
    assert load_map(p, unknown="free").free_cells == 146586
    # world <-> cell round trip on the real map
    r, c = np.argwhere(~m.grid)[0]
    assert m.world_to_cell(*m.cell_to_world(r, c)) == (r, c)


def test_real_depot():
    m = load_map(_shared("ros/depot.yaml"))
    assert m.shape == (307, 604)
    assert m.resolution == 0.05
    assert m.free_cells == 179481


def test_real_willow_with_ros_semantics():
    ch, names = image_channels(_shared("ros/willow-full.pgm"))
    assert ch.shape[:2] == (526, 584)
    occ, unknown = ros_occupancy(ch, names)  # default thresholds 0.65 / 0.196
    assert int((~(occ | unknown)).sum()) == 134715
    assert int(unknown.sum()) == 165508


# -- a map_server image read without its YAML -------------------------------------------

DEFAULTS = "image: m.pgm\nresolution: 0.1\nnegate: {}\noccupied_thresh: 0.65\nfree_thresh: 0.196\n"


@pytest.mark.parametrize("unknown", ["occupied", "free"])
@pytest.mark.parametrize("negate", [0, 1])
def test_image_with_unknown_is_read_as_its_yaml_with_default_thresholds(tmp_path, unknown, negate):
    """``unknown=`` given for an image: map_server's trinary rule, its default thresholds,
    ``invert`` as ``negate`` - the grid of a YAML with those values."""
    y = write_yaml(tmp_path, DEFAULTS.format(negate))
    direct = load_map(tmp_path / "m.pgm", unknown=unknown, invert=bool(negate))
    assert direct.grid.tolist() == load_map(y, unknown=unknown).grid.tolist()
    assert direct.source == str(tmp_path / "m.pgm") and direct.resolution is None


def test_image_with_unknown_refuses_a_threshold(tmp_path):
    write_pgm(tmp_path / "m.pgm", (ROW, ROW))
    with pytest.raises(ValueError, match=r"threshold .* unknown="):
        load_map(tmp_path / "m.pgm", unknown="occupied", threshold=0.3)
    with pytest.raises(ValueError, match="unknown must be 'occupied' or 'free'"):
        load_map(tmp_path / "m.pgm", unknown="yes")


def _ros_images():
    """The shared ROS images with the YAML that names each (None for an image alone)."""
    return [("ros/tb3_sandbox.pgm", "ros/tb3_sandbox.yaml"), ("ros/depot.pgm", "ros/depot.yaml"),
            ("ros/willow-full.pgm", None)]


@pytest.mark.parametrize("image, yaml", _ros_images())
@pytest.mark.parametrize("unknown", ["occupied", "free"])
def test_real_ros_image_with_unknown_equals_a_yaml_with_default_thresholds(tmp_path, image, yaml,
                                                                            unknown):
    p = _shared(image)
    direct = load_map(p, unknown=unknown)
    # a YAML with map_server's defaults naming the shared image reads the same grid
    y = tmp_path / "defaults.yaml"
    y.write_text(f"image: {p}\nresolution: 0.05\n")
    assert np.array_equal(direct.grid, load_map(y, unknown=unknown).grid)
    if yaml is None:
        return
    own = parse_map_yaml(_shared(yaml).read_text())
    beside = load_map(_shared(yaml), unknown=unknown)
    if (own.get("occupied_thresh", 0.65), own.get("free_thresh", 0.196), own.get("negate", 0)) \
            == (0.65, 0.196, 0):
        assert np.array_equal(direct.grid, beside.grid)  # tb3_sandbox
    else:
        # depot's free_thresh 0.25 reads grey 205 (p = 0.196...) as free; the defaults do not
        differ = direct.grid != beside.grid
        grey = np.rint(image_channels(p)[0][:, :, 0] * 255)
        assert differ.any() == (unknown == "occupied") and (grey[differ] == 205).all()


def test_real_ros_images_with_unknown_counts():
    assert load_map(_shared("ros/tb3_sandbox.pgm"), unknown="occupied").free_cells == 7903
    willow = _shared("ros/willow-full.pgm")
    assert load_map(willow, unknown="occupied").free_cells == 134715
    assert load_map(willow, unknown="free").free_cells == 134715 + 165508


# -- the warning when an image holds map_saver's unknown grey ---------------------------

def _one_warning(fn, *args, **kw):
    from hpf_jax.io import UnknownCellsWarning

    with pytest.warns(UnknownCellsWarning) as record:
        m = fn(*args, **kw)
    assert len(record) == 1 and issubclass(record[0].category, UserWarning)
    assert record[0].filename == __file__  # attributed to the caller, not to the reader
    return m, str(record[0].message)


def _no_warning(fn, *args, **kw):
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        return fn(*args, **kw)


@pytest.mark.parametrize("image, yaml, grey_205", [
    ("ros/tb3_sandbox.pgm", "ros/tb3_sandbox.yaml", 138683),
    ("ros/depot.pgm", "ros/depot.yaml", 8894),
    ("ros/willow-full.pgm", None, 146586),
])
def test_real_ros_image_without_unknown_warns(image, yaml, grey_205):
    p = _shared(image)
    before = np.asarray(image_channels(p)[0][:, :, 0]) < 0.5  # the threshold's reading
    m, msg = _one_warning(load_map, p)
    assert np.array_equal(m.grid, before)  # the grid is what it was
    h, w = m.shape
    assert str(p) in msg and f"{grey_205} of {h * w} pixels" in msg
    assert "read them as free" in msg
    assert "unknown='occupied'" in msg and "unknown='free'" in msg
    if yaml is None:
        assert ".yaml" not in msg
    else:
        assert str(_shared(yaml)) in msg
        # depot.yaml's free_thresh (0.25) reads this grey as free: offered as the map's own
        # reading, not as a way to read the grey as unknown
        own = np.asarray(load_map(_shared(yaml), unknown="occupied").grid)
        frees_it = not own[np.abs(image_channels(p)[0][:, :, 0] * 255 - 205) < 1e-6].any()
        assert frees_it == (image == "ros/depot.pgm")
        assert ("reads this grey as free too" in msg) == frees_it
        assert (f"load the map_server YAML beside it that names this image, {_shared(yaml)}, or" in msg) != frees_it
    _no_warning(load_map, p, unknown="occupied")
    _no_warning(load_map, p, unknown="free")
    # a threshold given is the reading asked for: the same grid, no warning
    assert np.array_equal(_no_warning(load_map, p, threshold=0.5).grid, before)


def test_tb3_sandbox_image_reads_as_before():
    m, _ = _one_warning(load_map, _shared("ros/tb3_sandbox.pgm"))
    assert m.free_cells == 146586


def test_warning_names_the_yaml_that_names_the_image(tmp_path):
    rows = [[205] * 6, [254, 254, 0, 205, 205, 254]]
    write_pgm(tmp_path / "scan.pgm", rows)
    (tmp_path / "other.yaml").write_text("image: other.pgm\nresolution: 0.1\n")
    (tmp_path / "broken.yaml").write_text("image: [\n")
    _, msg = _one_warning(load_map, tmp_path / "scan.pgm")
    assert "8 of 12 pixels" in msg and ".yaml" not in msg
    (tmp_path / "site.yaml").write_text(f"image: {tmp_path / 'scan.pgm'}\nresolution: 0.1\n")
    _, msg = _one_warning(load_map, tmp_path / "scan.pgm")
    assert str(tmp_path / "site.yaml") in msg and "other.yaml" not in msg
    # a threshold given is the reading asked for: no warning, whatever it makes of the grey
    assert _no_warning(load_map, tmp_path / "scan.pgm", threshold=0.9).free_cells == 3


def test_inverted_image_warns_on_the_inverted_unknown_grey(tmp_path):
    """Read with ``invert=True``, map_server's ``negate`` makes 50 its unknown grey: 205 is
    occupied (no warning), 50 free by the threshold (a warning)."""
    write_pgm(tmp_path / "neg.pgm", [[50] * 6, [0, 0, 254, 50, 50, 0]])
    _, msg = _one_warning(load_map, tmp_path / "neg.pgm", invert=True)
    assert "8 of 12 pixels" in msg and "are grey 50" in msg and "read them as free" in msg
    m = load_map(tmp_path / "neg.pgm", invert=True, unknown="occupied")
    assert m.grid.tolist() == [[True] * 6, [False, False, True, True, True, False]]
    write_pgm(tmp_path / "pos.pgm", [[205] * 6, [254, 254, 0, 205, 205, 254]])
    assert _no_warning(load_map, tmp_path / "pos.pgm", invert=True).grid[0].all()


def test_few_unknown_grey_pixels_do_not_warn(tmp_path):
    rows = np.full((20, 20), 254, np.uint8)
    rows[3, 4] = 205  # 1 pixel in 400: a grey level of an ordinary picture
    write_pgm(tmp_path / "a.pgm", rows)
    assert _no_warning(load_map, tmp_path / "a.pgm").free_cells == 400
