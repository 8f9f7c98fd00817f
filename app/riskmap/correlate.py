"""Correlation of an impact kernel with a layer: the sums of (3.11), (3.13).

``out[i, j] = sum_{a, b} K[a, b] * L[i + a - R_r, j + b - R_c]`` with ``(R_r, R_c)`` the kernel's
centre and the layer taken as 0 outside the map. :func:`correlate_direct` is the plain per-cell
summation (the test oracle and the benchmark baseline); :class:`FFTCorrelator` computes the same
with real FFTs, caching each layer's spectrum per padded shape so that the many kernels of an
assessment share them.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
import scipy.fft as sfft
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]

__all__ = ["FFTCorrelator", "correlate_direct", "correlate_fft"]


def _check(kernel: FloatArray, layer_shape: tuple[int, ...]) -> tuple[int, int]:
    if kernel.ndim != 2 or kernel.shape[0] % 2 == 0 or kernel.shape[1] % 2 == 0:
        raise ValueError(f"kernel must be 2-D with odd sides, got shape {kernel.shape}")
    if len(layer_shape) != 2:
        raise ValueError(f"layer must be 2-D, got shape {layer_shape}")
    return kernel.shape[0] // 2, kernel.shape[1] // 2


def correlate_direct(kernel: FloatArray, layer: FloatArray) -> FloatArray:
    """Plain per-cell summation of the kernel-layer correlation (reference implementation).

    Examples
    --------
    >>> import numpy as np
    >>> k = np.array([[0.0, 0.0, 0.0], [0.0, 0.5, 0.5], [0.0, 0.0, 0.0]])
    >>> correlate_direct(k, np.array([[1.0, 2.0, 4.0]])).tolist()
    [[1.5, 3.0, 2.0]]
    """
    rr, rc = _check(kernel, layer.shape)
    n, m = layer.shape
    padded = np.zeros((n + 2 * rr, m + 2 * rc))
    padded[rr : rr + n, rc : rc + m] = layer
    kr, kc = kernel.shape
    out = np.empty((n, m))
    for i in range(n):
        for j in range(m):
            out[i, j] = float(np.sum(kernel * padded[i : i + kr, j : j + kc]))
    return out


def _padded_shape(layer_shape: tuple[int, int], radius: tuple[int, int]) -> tuple[int, int]:
    # a circular correlation of size >= N + R holds the linear one for the N output cells
    return (
        sfft.next_fast_len(layer_shape[0] + radius[0], real=True),
        sfft.next_fast_len(layer_shape[1] + radius[1], real=True),
    )


class FFTCorrelator:
    """Correlate kernels with a fixed set of layers by real FFT, caching the layer spectra.

    Parameters
    ----------
    layers : mapping of str to 2-D arrays
        The layers, all of the same shape.
    workers : int or None
        Threads for ``scipy.fft`` (``None`` = 1).

    Examples
    --------
    >>> import numpy as np
    >>> k = np.array([[0.0, 0.0, 0.0], [0.0, 0.5, 0.5], [0.0, 0.0, 0.0]])
    >>> c = FFTCorrelator({"d": np.array([[1.0, 2.0, 4.0]])})
    >>> np.round(c.correlate(k, ["d"])[0], 12).tolist()
    [[1.5, 3.0, 2.0]]
    """

    def __init__(self, layers: Mapping[str, FloatArray], workers: int | None = None) -> None:
        shapes = {np.shape(v) for v in layers.values()}
        if len(shapes) != 1:
            raise ValueError(f"layers must share one 2-D shape, got {shapes}")
        shape = shapes.pop()
        if len(shape) != 2:
            raise ValueError(f"layers must be 2-D, got shape {shape}")
        self.shape: tuple[int, int] = (int(shape[0]), int(shape[1]))
        self._layers = {k: np.asarray(v, dtype=np.float64) for k, v in layers.items()}
        self._workers = workers
        self._spectra: dict[tuple[str, tuple[int, int]], NDArray[np.complex128]] = {}

    def _layer_spectrum(self, name: str, pshape: tuple[int, int]) -> NDArray[np.complex128]:
        key = (name, pshape)
        if key not in self._spectra:
            self._spectra[key] = sfft.rfft2(self._layers[name], s=pshape, workers=self._workers)
        return self._spectra[key]

    def correlate(self, kernel: FloatArray, layer_names: Sequence[str]) -> list[FloatArray]:
        """Correlation of ``kernel`` with each named layer (one kernel FFT, one inverse per layer)."""
        rr, rc = _check(kernel, self.shape)
        n, m = self.shape
        # offsets of |d| >= N never reach the map from any of its cells: crop them
        if rr > n - 1 or rc > m - 1:
            cr, cc = min(rr, n - 1), min(rc, m - 1)
            kernel = kernel[rr - cr : rr + cr + 1, rc - cc : rc + cc + 1]
            rr, rc = cr, cc
        pshape = _padded_shape(self.shape, (rr, rc))
        kspec = np.conj(sfft.rfft2(kernel, s=pshape, workers=self._workers))
        out = []
        for name in layer_names:
            circ = sfft.irfft2(self._layer_spectrum(name, pshape) * kspec, s=pshape, workers=self._workers)
            # circ[s] = sum_a K[a] L[a + s]; the cell i is the lag s = i - R
            rows = np.r_[pshape[0] - rr : pshape[0], 0 : n - rr]
            cols = np.r_[pshape[1] - rc : pshape[1], 0 : m - rc]
            out.append(np.ascontiguousarray(circ[np.ix_(rows, cols)]))
        return out

    def drop_cache(self) -> None:
        """Forget the cached layer spectra."""
        self._spectra.clear()


def correlate_fft(kernel: FloatArray, layer: FloatArray, workers: int | None = None) -> FloatArray:
    """FFT correlation of one kernel with one layer (same result as :func:`correlate_direct`).

    Examples
    --------
    >>> import numpy as np
    >>> k = np.zeros((3, 3)); k[1, 1] = 1.0
    >>> L = np.arange(6.0).reshape(2, 3)
    >>> bool(np.allclose(correlate_fft(k, L), L))
    True
    """
    return FFTCorrelator({"layer": layer}, workers=workers).correlate(kernel, ["layer"])[0]
