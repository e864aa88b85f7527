"""Generate the small PNG textures of the office scenes (rewrites assets/textures/).

Why PNG textures and not only MuJoCo's builtin ones: MuJoCo's builtin ``mark="random"``
speckle comes from one fixed random stream, so every builtin texture of the same size shows
the same dots, and single-texel dots alias at the cameras' distances (0.5-4 m, ~1-2 cm per
pixel at 320x240). SIFT wants blobs and corners at several scales that differ from panel to
panel. Each texture here is a 128x128 palette PNG (a few KB, all of them well under 200 KB):
quantized multi-octave noise ("posters", "plaster"), bricks with per-brick shades and
stains, and wood grain with knots. The images are used as MuJoCo ``type="cube"``
textures with ``texuniform="false"``, so every face of a box shows the whole image once,
stretched to the face: wall panels are kept about 1-1.5 m long for that reason.

Randomness comes from one seeded ``numpy.random.Generator`` per texture, so the files are
reproducible byte for byte.
"""

from __future__ import annotations

import struct
import zlib
from pathlib import Path

import numpy as np
from scipy import ndimage

SIZE = 128
OUT = Path(__file__).resolve().parent / "textures"
SEED = 20240612


def _write_png_palette(path: Path, index: np.ndarray, palette: np.ndarray) -> None:
    """Write an 8-bit palette PNG (colour type 3) with zlib only, no imaging library."""
    h, w = index.shape

    def chunk(tag: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + tag + data + struct.pack(">I", zlib.crc32(tag + data))

    raw = b"".join(b"\x00" + index[r].astype(np.uint8).tobytes() for r in range(h))
    png = b"\x89PNG\r\n\x1a\n"
    png += chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 3, 0, 0, 0))
    png += chunk(b"PLTE", palette.astype(np.uint8).tobytes())
    png += chunk(b"IDAT", zlib.compress(raw, 9))
    png += chunk(b"IEND", b"")
    path.write_bytes(png)


def _octave_noise(rng: np.random.Generator, sigmas: tuple[float, ...]) -> np.ndarray:
    """Sum of Gaussian-smoothed white noise at several scales, normalised to [0, 1]."""
    acc = np.zeros((SIZE, SIZE))
    for s in sigmas:
        layer = ndimage.gaussian_filter(rng.standard_normal((SIZE, SIZE)), s, mode="wrap")
        acc += layer / (layer.std() + 1e-12)
    acc -= acc.min()
    return acc / (acc.max() + 1e-12)


def _quantize(v: np.ndarray, levels: int) -> np.ndarray:
    """Equal-population quantization, so every palette colour covers about the same area."""
    edges = np.quantile(v, np.linspace(0, 1, levels + 1)[1:-1])
    return np.digitize(v, edges)


def poster(rng: np.random.Generator, palette: np.ndarray) -> np.ndarray:
    """Multi-scale blobs with sharp, quantized contours: many scale-space extrema for SIFT."""
    return _quantize(_octave_noise(rng, (1.5, 3.0, 6.0)), len(palette))


def plaster(rng: np.random.Generator, palette: np.ndarray) -> np.ndarray:
    """Finer mottled plaster: mostly small blobs."""
    return _quantize(_octave_noise(rng, (1.0, 2.0)), len(palette))


def brick(rng: np.random.Generator, palette: np.ndarray) -> np.ndarray:
    """Running-bond bricks, each with its own shade, plus stains; index 0 is the mortar."""
    bh, bw = 16, 32
    yy, xx = np.mgrid[0:SIZE, 0:SIZE]
    row = yy // bh
    shift = (row % 2) * (bw // 2)
    col = (xx + shift) // bw
    shade = rng.integers(1, len(palette), size=(SIZE // bh + 1, SIZE // bw + 2))
    idx = shade[row, col]
    stain = _octave_noise(rng, (2.0, 4.0)) > 0.7
    idx = np.where(stain, np.maximum(idx - 1, 1), idx)
    mortar = (yy % bh < 2) | ((xx + shift) % bw < 2)
    return np.where(mortar, 0, idx)


def wood(rng: np.random.Generator, palette: np.ndarray) -> np.ndarray:
    """Wood grain: warped stripes with a few dark knots."""
    yy, xx = np.mgrid[0:SIZE, 0:SIZE].astype(float)
    warp = _octave_noise(rng, (6.0, 12.0))
    grain = np.sin(2 * np.pi * (xx / 11.0 + 2.5 * warp)) * 0.5 + 0.5
    grain += 0.35 * _octave_noise(rng, (1.0,))
    idx = _quantize(grain, len(palette) - 1) + 1
    for _ in range(4):
        cy, cx = rng.uniform(0, SIZE, 2)
        ry, rx = rng.uniform(3, 8), rng.uniform(2, 5)
        knot = ((yy - cy) / ry) ** 2 + ((xx - cx) / rx) ** 2 < 1.0
        idx[knot] = 0
    return idx


def _pal(*rgb: tuple[int, int, int]) -> np.ndarray:
    return np.array(rgb, dtype=np.uint8)


# name -> (pattern, palette); every texture has its own palette so materials are told apart.
TEXTURES = {
    "poster_a": (poster, _pal((30, 40, 90), (70, 110, 170), (200, 200, 210), (240, 190, 60),
                              (180, 60, 40))),
    "poster_b": (poster, _pal((20, 70, 40), (90, 150, 80), (220, 230, 200), (120, 40, 110),
                              (240, 120, 160))),
    "poster_c": (poster, _pal((60, 30, 20), (170, 90, 40), (240, 220, 170), (40, 120, 140),
                              (10, 20, 30))),
    "poster_d": (poster, _pal((90, 90, 100), (160, 40, 40), (230, 230, 230), (40, 40, 40),
                              (60, 140, 200))),
    "plaster_a": (plaster, _pal((150, 150, 140), (185, 182, 170), (215, 212, 200),
                                (110, 110, 105))),
    "plaster_b": (plaster, _pal((140, 155, 170), (175, 190, 200), (210, 220, 225),
                                (95, 105, 120))),
    "brick": (brick, _pal((200, 195, 185), (150, 60, 40), (170, 80, 50), (120, 45, 35),
                          (185, 105, 70), (100, 60, 50))),
    "wood_a": (wood, _pal((50, 30, 15), (150, 100, 55), (175, 125, 70), (120, 80, 40),
                          (200, 150, 95))),
    "wood_b": (wood, _pal((40, 25, 20), (110, 70, 50), (140, 95, 65), (85, 55, 40),
                          (165, 120, 85))),
}


def main(out: Path = OUT) -> int:
    """Write every texture into ``out``; return the total size in bytes."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    total = 0
    for k, (name, (pattern, palette)) in enumerate(TEXTURES.items()):
        rng = np.random.default_rng([SEED, k])
        index = pattern(rng, palette)
        path = out / f"{name}.png"
        _write_png_palette(path, index, palette)
        total += path.stat().st_size
        print(f"{path.name}: {path.stat().st_size} bytes")
    print(f"total {total} bytes")
    return total


if __name__ == "__main__":
    main()
