"""A PNG reader for the tests, written from the specification (W3C PNG, Second Edition: chunks in
section 5, the five scanline filters in section 9), independent of solver/formats/png.py, which
only writes Paeth: 8-bit RGB, not interlaced; the pixels, the print resolution (pHYs) and the
tEXt keywords. Where PIL is installed, read_png also checks that PIL reads the same pixels."""
from __future__ import annotations

import struct
import zlib
from pathlib import Path

import numpy as np

SIGNATURE = b"\x89PNG\r\n\x1a\n"


def chunks(data: bytes):
    """(type, body) of every chunk, checking each CRC."""
    assert data[:8] == SIGNATURE, "not a PNG"
    at = 8
    while at < len(data):
        n = struct.unpack(">I", data[at:at + 4])[0]
        kind, body = data[at + 4:at + 8], data[at + 8:at + 8 + n]
        assert struct.unpack(">I", data[at + 8 + n:at + 12 + n])[0] == zlib.crc32(kind + body), kind
        yield kind, body
        at += 12 + n


def _unfilter(raw: np.ndarray, h: int, w: int) -> np.ndarray:
    """Undo the scanline filters (None, Sub, Up, Average, Paeth; 3 bytes per pixel). A pixel
    depends on its left, upper and upper-left neighbours, so the pixels of one anti-diagonal
    (x + y constant) are independent: undone one diagonal at a time."""
    rows = raw.reshape(h, 1 + 3 * w)
    kind, line = rows[:, 0].astype(np.int64), rows[:, 1:].reshape(h, w, 3).astype(np.int64)
    assert kind.max(initial=0) <= 4, "unknown filter type"
    out = np.zeros((h + 1, w + 1, 3), np.int64)  # padded by a zero row above and column left
    for d in range(h + w - 1):
        y = np.arange(max(0, d - w + 1), min(h, d + 1))
        x = d - y
        a, b, c = out[y + 1, x], out[y, x + 1], out[y, x]
        p = a + b - c
        pa, pb, pc = np.abs(p - a), np.abs(p - b), np.abs(p - c)
        paeth = np.where((pa <= pb) & (pa <= pc), a, np.where(pb <= pc, b, c))
        k = kind[y][:, None]
        pred = np.select([k == 0, k == 1, k == 2, k == 3], [0 * a, a, b, (a + b) // 2], paeth)
        out[y + 1, x + 1] = (line[y, x] + pred) % 256
    return out[1:, 1:].astype(np.uint8)


def read_png(path) -> dict:
    """{"rgb": (H, W, 3) uint8, "dpi": float or None, "text": {key: value}} of an 8-bit RGB PNG."""
    data = Path(path).read_bytes()
    found = list(chunks(data))
    assert found[0][0] == b"IHDR" and found[-1][0] == b"IEND"
    w, h, depth, colour, comp, filt, inter = struct.unpack(">IIBBBBB", found[0][1])
    assert (depth, colour, comp, filt, inter) == (8, 2, 0, 0, 0), "8-bit RGB, not interlaced"
    raw = np.frombuffer(zlib.decompress(b"".join(b for k, b in found if k == b"IDAT")), np.uint8)
    rgb = _unfilter(raw, h, w)
    dpi = None
    for kind, body in found:
        if kind == b"pHYs":
            x, y, unit = struct.unpack(">IIB", body)
            assert x == y and unit == 1
            dpi = x * 0.0254
    text = dict(body.decode("latin-1").split("\0", 1) for kind, body in found if kind == b"tEXt")
    try:
        from PIL import Image
    except ImportError:
        pass
    else:
        assert np.array_equal(np.asarray(Image.open(path).convert("RGB")), rgb), "PIL reads other pixels"
    return {"rgb": rgb, "dpi": dpi, "text": text}
