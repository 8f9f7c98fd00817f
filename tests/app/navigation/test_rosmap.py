"""The one ROS map_server reader (cloud and simulator): yaml fields, map_server's classification rules,
image decoding, typed errors. The nine carried maps are read through both adapters in
``tests/sim/robot/test_maps.py`` and ``tests/app/navigator/robots/test_maps.py``."""

from __future__ import annotations

import io

import numpy as np
import pytest
from PIL import Image

from app.navigation.rosmap import (
    MapFormatError,
    MapMetadata,
    classify_grey,
    decode_map_image,
    grey_from_pixels,
    parse_map_yaml,
    read_map_server,
)


def _png(arr: np.ndarray, mode: str | None = None) -> bytes:
    buf = io.BytesIO()
    (Image.fromarray(arr) if mode is None else Image.fromarray(arr).convert(mode)).save(buf, format="PNG")
    return buf.getvalue()


def test_yaml_fields_and_defaults() -> None:
    m = parse_map_yaml("image: 'a b.pgm'\nresolution: 0.05\norigin: [-1.0, -2, 0.5]  # c\n"
                       "negate: 1\noccupied_thresh: 0.7\nmode: scale\n")
    assert (m.image, m.resolution_m, m.origin_x_m, m.origin_y_m, m.origin_yaw_rad) == ("a b.pgm", 0.05, -1.0,
                                                                                        -2.0, 0.5)
    assert m.negate and m.occupied_thresh == 0.7 and m.free_thresh == 0.196 and m.mode == "scale"
    d = parse_map_yaml("image: a.pgm\nresolution: 1\norigin: [0, 0, 0]\n\n# only comments\n")
    assert (d.negate, d.occupied_thresh, d.free_thresh, d.mode) == (False, 0.65, 0.196, "trinary")
    assert parse_map_yaml("image: a.pgm\nresolution: 1\norigin: [0, 0, 0]\nnegate: true\n").negate


@pytest.mark.parametrize(("text", "what"), [
    ("resolution: 0.05\norigin: [0, 0, 0]", "image"),
    ("image: a.pgm\norigin: [0, 0, 0]", "resolution"),
    ("image: a.pgm\nresolution: 0.05\n", "origin"),
    ("image: a.pgm\nresolution: 0\norigin: [0, 0, 0]", "resolution"),
    ("image: a.pgm\nresolution: -1\norigin: [0, 0, 0]", "resolution"),
    ("image: a.pgm\nresolution: fine\norigin: [0, 0, 0]", "resolution"),
    ("image: a.pgm\nresolution: 0.05\norigin: [0, 0]", "origin"),
    ("image: a.pgm\nresolution: 0.05\norigin: [0, nan, 0]", "origin"),
    ("image: a.pgm\nresolution: 0.05\norigin: [0, 0, 0]\nnegate: 2", "negate"),
    ("image: a.pgm\nresolution: 0.05\norigin: [0, 0, 0]\nfree_thresh: 1.5", "free_thresh"),
    ("image: a.pgm\nresolution: 0.05\norigin: [0, 0, 0]\nthis line has no colon", "cannot parse"),
])
def test_bad_yaml_is_a_typed_error_naming_the_field(text: str, what: str) -> None:
    with pytest.raises(MapFormatError, match=what):
        parse_map_yaml(text)
    assert issubclass(MapFormatError, ValueError)


def test_negate_and_thresholds_follow_map_server() -> None:
    img = np.array([[0, 50, 100, 150, 200, 205, 206, 254, 255]], dtype=np.uint8)
    meta = MapMetadata("x", 1.0, negate=False, occupied_thresh=0.65, free_thresh=0.196)
    occ, free, p_kept = classify_grey(grey_from_pixels(img), meta)
    p = (255 - img[0].astype(float)) / 255
    assert np.array_equal(occ[0], p > 0.65) and np.array_equal(free[0], p < 0.196)
    assert np.array_equal(p_kept[0], p)
    neg, _, _ = classify_grey(grey_from_pixels(img), MapMetadata("x", 1.0, negate=True))
    assert np.array_equal(neg[0], img[0] / 255 > 0.65)
    # colour is averaged, alpha dropped: the same classes from grey, RGB and RGBA pixels
    rgb = np.repeat(img[..., None], 3, axis=2)
    rgba = np.concatenate([rgb, np.zeros_like(img)[..., None]], axis=2)
    for pixels in (rgb, rgba, np.stack([img, img], axis=2)):
        assert np.array_equal(classify_grey(grey_from_pixels(pixels), meta)[0], occ)


def test_rows_are_flipped_so_row0_is_the_bottom() -> None:
    occ, free, _ = classify_grey(np.array([[0, 254], [205, 254]]), MapMetadata("x", 1.0))
    assert occ.tolist() == [[False, False], [True, False]] and free.tolist() == [[False, True], [False, True]]
    assert occ.flags.c_contiguous and free.flags.c_contiguous


def test_image_decoding_grey_palette_colour_and_16_bit() -> None:
    grey = np.array([[0, 100], [205, 254]], dtype=np.uint8)
    assert np.array_equal(decode_map_image(_png(grey)), grey.astype(float))
    assert np.array_equal(decode_map_image(_png(grey, "P")), grey.astype(float))     # palette
    assert np.array_equal(decode_map_image(_png(grey, "RGBA")), grey.astype(float))  # colour + alpha
    sixteen = (grey.astype(np.uint16) * 257).astype(np.uint16)
    assert np.allclose(decode_map_image(_png(sixteen)), grey.astype(float))          # 16-bit, scaled
    with pytest.raises(OSError):
        decode_map_image(b"not an image")
    with pytest.raises(MapFormatError):
        grey_from_pixels(np.zeros((1, 1, 1, 1)))


def test_read_map_server_reads_the_image_it_names_and_types_its_failures() -> None:
    files = {"m.png": _png(np.array([[0, 254, 254], [254, 254, 205]], np.uint8))}
    yaml_text = "image: m.png\nresolution: 0.1\norigin: [1.0, 2.0, 0.0]\n"
    m = read_map_server(yaml_text, files.__getitem__)
    assert m.frame.shape == (2, 3) and m.frame.row0 == "south" and not m.frame.has_wgs84
    assert (m.frame.origin_x_m, m.frame.origin_y_m, m.frame.cell_size_m) == (1.0, 2.0, 0.1)
    r, c = m.frame.local_to_cell(1.05, 2.15)  # top-left pixel: occupied
    assert bool(m.occupied[r, c]) and m.meta.image == "m.png"

    def missing(name: str) -> bytes:
        raise FileNotFoundError(name)

    with pytest.raises(MapFormatError, match=r"cannot read map image m\.png"):
        read_map_server(yaml_text, missing)
    with pytest.raises(MapFormatError, match="cannot read map image"):
        read_map_server(yaml_text, lambda name: b"garbage")
    with pytest.raises(MapFormatError, match="resolution"):
        read_map_server("image: m.png\norigin: [0, 0, 0]\n", files.__getitem__)
