"""EXR lightmap files: exact float32 round trip, header attributes, atomic writes, backends."""
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from solver.core.errors import SolverError

OpenEXR = pytest.importorskip("OpenEXR")
from solver.formats.exr import read_exr, write_exr  # noqa: E402

ROOT = Path(__file__).absolute().parent.parent


def test_round_trip_exact_and_orientation(tmp_path):
    rng = np.random.default_rng(1)
    img = rng.random((7, 11)).astype(np.float32) * 1000
    img[0, :] = 5.0  # row 0 = top
    write_exr(tmp_path / "a.exr", img, {"hemilux:unit": "lux"})
    back, header = read_exr(tmp_path / "a.exr")
    assert back.dtype == np.float32 and back.shape == (7, 11)
    assert np.array_equal(back, img)
    assert header["compression"] == "zip"
    # an independent reader agrees on the channel name and the row order
    with OpenEXR.File(str(tmp_path / "a.exr")) as f:
        assert list(f.channels()) == ["Y"]
        assert np.array_equal(f.channels()["Y"].pixels[0], np.full(11, 5.0, np.float32))
    assert os.listdir(tmp_path) == ["a.exr"]


def test_float64_input_is_stored_as_float32(tmp_path):
    img = np.array([[0.1, 1e-3], [3.0, 1e6]])
    write_exr(tmp_path / "b.exr", img)
    back, _ = read_exr(tmp_path / "b.exr")
    assert np.array_equal(back, img.astype(np.float32))


def test_header_attributes(tmp_path):
    attrs = {"hemilux:unit": "W/m2", "hemilux:resolution": 256, "hemilux:mean": 123.456,
             "hemilux:params": json.dumps({"a": 1}), "hemilux:flag": True, "hemilux:n": np.int64(3)}
    write_exr(tmp_path / "c.exr", np.ones((2, 3)), attrs)
    _, header = read_exr(tmp_path / "c.exr")
    assert header["hemilux:unit"] == "W/m2"
    assert header["hemilux:resolution"] == 256 and isinstance(header["hemilux:resolution"], int)
    assert header["hemilux:mean"] == pytest.approx(123.456, rel=1e-7)  # EXR float attributes: 32 bit
    assert header["hemilux:mean"] == float(np.float32(123.456))
    assert json.loads(header["hemilux:params"]) == {"a": 1}
    assert header["hemilux:flag"] == 1 and header["hemilux:n"] == 3


@pytest.mark.parametrize("image,attrs,fragment", [
    (np.ones((2, 2, 3)), {}, "2-D"),
    (np.ones((0, 4)), {}, "2-D"),
    (np.array([["a"]]), {}, "numeric"),
    (np.ones((2, 2)), {"compression": "zip"}, "standard"),
    (np.ones((2, 2)), {"x": [1, 2]}, "str, int or float"),
    (np.ones((2, 2)), {"": 1}, "non-empty"),
])
def test_bad_input_writes_nothing(tmp_path, image, attrs, fragment):
    with pytest.raises(SolverError, match=fragment):
        write_exr(tmp_path / "d.exr", image, attrs)
    assert os.listdir(tmp_path) == []


def test_missing_folder_and_bad_files(tmp_path):
    with pytest.raises(SolverError, match="does not exist"):
        write_exr(tmp_path / "no" / "e.exr", np.ones((2, 2)))
    with pytest.raises(SolverError, match="not found"):
        read_exr(tmp_path / "none.exr")
    (tmp_path / "junk.exr").write_bytes(b"this is not an exr file")
    with pytest.raises(SolverError, match="junk.exr"):
        read_exr(tmp_path / "junk.exr")


def test_rgb_file_is_refused(tmp_path):
    with OpenEXR.File({"compression": OpenEXR.ZIP_COMPRESSION}, {"RGB": np.ones((2, 2, 3), np.float32)}) as f:
        f.write(str(tmp_path / "rgb.exr"))
    with pytest.raises(SolverError, match="channel"):
        read_exr(tmp_path / "rgb.exr")


def _bundled_oiio_path():
    try:
        import importlib.util
        spec = importlib.util.find_spec("bpy")
    except (ImportError, ValueError):
        return None
    if spec is None or not spec.submodule_search_locations:
        return None
    for cand in Path(list(spec.submodule_search_locations)[0]).glob("*/python/lib/python*/site-packages"):
        if (cand / "OpenImageIO").exists():
            return cand
    return None


@pytest.mark.slow
@pytest.mark.skipif(_bundled_oiio_path() is None, reason="OpenImageIO (bundled with bpy) not found")
def test_openimageio_backend_writes_the_same_file(tmp_path):
    """Blender's fallback: written through OpenImageIO in a separate process (its site-packages are
    not on sys.path outside Blender), read back with OpenEXR."""
    img = (np.arange(12, dtype=np.float32).reshape(3, 4) + 0.25) * 7
    np.save(tmp_path / "img.npy", img)
    code = (f"import sys; sys.path.insert(0, {str(_bundled_oiio_path())!r}); sys.path.insert(0, {str(ROOT)!r})\n"
            "import numpy as np\nfrom solver.formats.exr import write_exr, read_exr\n"
            f"img = np.load({str(tmp_path / 'img.npy')!r})\n"
            f"write_exr({str(tmp_path / 'o.exr')!r}, img, {{'hemilux:unit': 'lux', 'hemilux:resolution': 64,"
            " 'hemilux:mean': 1.5}, backend='oiio')\n"
            f"back, h = read_exr({str(tmp_path / 'o.exr')!r}, backend='oiio')\n"
            "assert np.array_equal(back, img), back\nassert h['hemilux:resolution'] == 64\n")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    back, header = read_exr(tmp_path / "o.exr")
    assert np.array_equal(back, img)
    assert header["hemilux:unit"] == "lux" and header["hemilux:resolution"] == 64
    assert header["hemilux:mean"] == 1.5 and header["compression"] == "zip"
    assert sorted(os.listdir(tmp_path)) == ["img.npy", "o.exr"]


def test_unknown_backend(tmp_path):
    with pytest.raises(SolverError, match="backend"):
        write_exr(tmp_path / "f.exr", np.ones((2, 2)), backend="png")
