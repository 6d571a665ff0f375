"""The film: per-pixel sums over independent batches, the image with its standard errors,
and the files it is written to (HDF5 through the atomic writer of :mod:`scatterlib.io`,
tone-mapped sRGB PNG, OpenEXR).

Batch errors: batch r adds the sum S_r of its m_r sample estimates of a pixel. With
N = sum m_r, the pixel mean is x = sum S_r / N and its squared standard error

    err^2 = R / (R - 1) * sum_r (S_r - m_r x)^2 / N^2

(R batches; the batch-means estimator with unequal batch sizes), kept online as the three
sums sum S_r, sum S_r^2 and sum m_r S_r.
"""

from __future__ import annotations

import contextlib
import json
import os
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from scatterlib.errors import ScatterlibError

FORMAT = "scatterlib-render"
FORMAT_VERSION = 1


class BatchFilm:
    """Accumulates batches of per-pixel sums (shape (npix, 3))."""

    def __init__(self, npix: int):
        self.s1 = np.zeros((npix, 3))
        self.s2 = np.zeros((npix, 3))
        self.sm = np.zeros((npix, 3))
        self.n = 0
        self.m2 = 0.0
        self.batches = 0

    def add(self, sums: np.ndarray, m: int) -> None:
        self.s1 += sums
        self.s2 += sums * sums
        self.sm += m * sums
        self.n += m
        self.m2 += float(m) * m
        self.batches += 1

    def mean(self) -> np.ndarray:
        return self.s1 / max(self.n, 1)

    def error(self) -> np.ndarray:
        if self.batches < 2:
            return np.full_like(self.s1, np.inf)
        x = self.mean()
        ss = self.s2 - 2.0 * x * self.sm + x * x * self.m2
        ss = np.maximum(ss, 0.0)
        return np.sqrt(ss * self.batches / (self.batches - 1)) / self.n


@dataclass
class Image:
    """A rendered image: linear RGB radiance (height, width, 3), its standard errors, and
    the run's attributes (scene JSON, spp, seed, seconds, paths/s, software version, ...)."""
    image: np.ndarray
    image_err: np.ndarray
    attrs: dict = field(default_factory=dict)

    @property
    def scene(self) -> dict:
        return json.loads(self.attrs["scene"])


def write_h5(path: str | Path, img: Image) -> Path:
    """HDF5 file: datasets ``image`` and ``image_err`` (height, width, 3), root attributes."""
    from scatterlib.io import atomic_h5

    if not (np.all(np.isfinite(img.image)) and np.all(np.isfinite(img.image_err))):
        raise ScatterlibError("non-finite pixel values; nothing written")
    try:
        with atomic_h5(path) as f:
            f.attrs["format"] = FORMAT
            f.attrs["format_version"] = FORMAT_VERSION
            for k, v in img.attrs.items():
                f.attrs[k] = int(v) if isinstance(v, bool) else v
            for name, data, what in (("image", img.image, "linear radiance per RGB channel"),
                                     ("image_err", img.image_err,
                                      "standard error of image (independent batches)")):
                ds = f.create_dataset(name, data=data, compression="gzip", compression_opts=1,
                                      shuffle=True)
                ds.attrs["long_name"] = what
                ds.attrs["dims"] = "height, width, channel (r, g, b); row 0 at the top"
    except OSError as exc:
        raise ScatterlibError(f"cannot write {path}: {exc.strerror or exc}") from None
    return Path(path)


def read_h5(path: str | Path) -> Image:
    import h5py

    with h5py.File(path, "r") as f:
        attrs = {k: (v.decode() if isinstance(v, bytes) else
                     (v.item() if isinstance(v, np.generic) else v)) for k, v in f.attrs.items()}
        return Image(f["image"][()], f["image_err"][()], attrs)


def srgb(linear: np.ndarray, exposure: float = 0.0) -> np.ndarray:
    """8-bit sRGB of linear radiance times 2^exposure (clipped; the sRGB transfer curve)."""
    x = np.clip(linear * 2.0 ** exposure, 0.0, 1.0)
    y = np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1.0 / 2.4) - 0.055)
    return np.round(y * 255.0).astype(np.uint8)


@contextlib.contextmanager
def _atomic(path: str | Path, suffix: str):
    from scatterlib.io import check_writable

    p = check_writable(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{p.name}.", suffix=suffix, dir=p.parent or ".")
    os.close(fd)
    try:
        yield tmp
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)
        os.replace(tmp, p)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


def write_png(path: str | Path, img: Image, exposure: float = 0.0) -> Path:
    """Tone-mapped sRGB PNG (exposure in stops) for looking at."""
    import matplotlib.image

    data = srgb(img.image, exposure)
    with _atomic(path, ".png") as tmp:
        matplotlib.image.imsave(tmp, data, format="png")
    return Path(path)


def write_exr(path: str | Path, img: Image) -> Path:
    """Linear float32 OpenEXR (RGB), e.g. for other image tools."""
    try:
        import OpenEXR
    except ImportError:
        raise ScatterlibError("writing EXR needs the OpenEXR package: pip install openexr") from None
    with _atomic(path, ".exr") as tmp:
        header = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage}
        with OpenEXR.File(header, {"RGB": img.image.astype(np.float32)}) as f:
            f.write(tmp)
    return Path(path)
