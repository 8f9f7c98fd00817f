"""Impact kernels: wind (§3.3.5, (3.7)) and the 2-D impact PDF on the map's cell grid.

Grid convention (the same as the layers): axis 0 is the row, increasing towards the *south*
(north-up raster, like a GeoTIFF); axis 1 is the column, increasing towards the *east*. A kernel
of shape ``(2 R_r + 1, 2 R_c + 1)`` has the failure point at its centre cell ``(R_r, R_c)``; the
sample at ``(north_m, east_m)`` falls in the cell ``(R_r - round(north/cell), R_c + round(east/cell))``.
Samples beyond the kernel are dropped and counted in :attr:`ImpactKernel.lost_mass`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from app.riskmap.aircraft import Normal
from app.riskmap.descent import ImpactSamples

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

MAX_KERNEL_CELLS = 16_000_000
"""Largest kernel :func:`build_kernel` accepts (seven float64 arrays: ~0.9 GB)."""

__all__ = [
    "MAX_KERNEL_CELLS",
    "ImpactKernel",
    "apply_wind",
    "build_kernel",
    "kernel_radius_cells",
    "pdf_by_wind_slices",
    "sample_wind",
]


def sample_wind(
    speed_mps: Normal, direction_rad: Normal, n: int, rng: np.random.Generator
) -> tuple[FloatArray, FloatArray]:
    """Wind velocity samples (north, east) [m/s]: speed N(.,.) truncated at 0, direction N(.,.).

    ``direction_rad`` is the NED direction the air moves *towards* (0 = towards north).

    Examples
    --------
    >>> import numpy as np
    >>> wn, we = sample_wind(Normal(0.0, 0.0), Normal(1.0, 0.0), 2, np.random.default_rng(0))
    >>> wn.tolist(), we.tolist()
    ([0.0, 0.0], [0.0, 0.0])
    """
    sp = speed_mps.sample(rng, n, low=0.0)
    di = direction_rad.sample(rng, n)
    return np.asarray(sp * np.cos(di)), np.asarray(sp * np.sin(di))


def apply_wind(
    samples: ImpactSamples, wind_north_mps: FloatArray, wind_east_mps: FloatArray
) -> ImpactSamples:
    """Move air-frame impacts to the ground frame (§3.3.5).

    Each sample is shifted by its wind velocity times its drop time. This is (3.7) in Monte Carlo
    form: grouping the samples by drop time ``t_k`` gives the slices ``M_k`` with weights ``p_k``,
    each shifted by ``wind * t_k`` (see :func:`pdf_by_wind_slices` for the slice form). For the
    ballistic and parachute descents the wind also adds to the horizontal impact velocity.

    Examples
    --------
    >>> import numpy as np
    >>> one = np.ones(1)
    >>> s = ImpactSamples(0 * one, 0 * one, 2 * one, 0 * one, 0 * one, 5 * one, wind_adds_velocity=True)
    >>> w = apply_wind(s, 3 * one, 0 * one)
    >>> float(w.north_m[0]), float(w.v_north_mps[0])
    (6.0, 3.0)
    """
    if samples.in_ground_frame:
        return samples
    vn, ve = samples.v_north_mps, samples.v_east_mps
    if samples.wind_adds_velocity:
        vn, ve = vn + wind_north_mps, ve + wind_east_mps
    return replace(
        samples,
        north_m=samples.north_m + wind_north_mps * samples.drop_time_s,
        east_m=samples.east_m + wind_east_mps * samples.drop_time_s,
        v_north_mps=np.asarray(vn),
        v_east_mps=np.asarray(ve),
        in_ground_frame=True,
    )


@dataclass(frozen=True)
class ImpactKernel:
    """2-D impact PDF of one descent event relative to the failure point, on the map's grid.

    Attributes
    ----------
    pdf : probability of impact in each cell; sums to ``1 - lost_mass``.
    lethal_pdf_m2 : per cell, the sum over its samples of weight x A_exp(theta) [m2], i.e.
        PDF(u) x E[A_exp | u], the kernel of (3.11).
    mean_angle_rad, mean_speed_mps, mean_v_horizontal_mps, mean_v_down_mps, mean_energy_j :
        per-cell expectations (NaN where no sample fell).
    cell_size_m : cell edge.
    lost_mass : probability of impact outside the kernel.
    expected_energy_j : E[E_imp] of (3.14) (mean energy of the samples on the kernel).
    expected_lethal_area_m2 : E[A_exp] over the samples on the kernel.
    mean_drop_time_s : mean drop time over all samples.
    n_samples : number of Monte Carlo samples.
    """

    pdf: FloatArray
    lethal_pdf_m2: FloatArray
    mean_angle_rad: FloatArray
    mean_speed_mps: FloatArray
    mean_v_horizontal_mps: FloatArray
    mean_v_down_mps: FloatArray
    mean_energy_j: FloatArray
    cell_size_m: float
    lost_mass: float
    expected_energy_j: float
    expected_lethal_area_m2: float
    mean_drop_time_s: float
    n_samples: int

    @property
    def center(self) -> tuple[int, int]:
        """Index of the failure-point cell."""
        return (self.pdf.shape[0] // 2, self.pdf.shape[1] // 2)

    def centroid_m(self) -> tuple[float, float]:
        """PDF centroid (north, east) [m] relative to the failure point."""
        r0, c0 = self.center
        rows, cols = np.indices(self.pdf.shape)
        m = float(self.pdf.sum())
        north = float(((r0 - rows) * self.pdf).sum()) / m * self.cell_size_m
        east = float(((cols - c0) * self.pdf).sum()) / m * self.cell_size_m
        return north, east


def kernel_radius_cells(
    samples: ImpactSamples, cell_size_m: float, max_radius_cells: tuple[int, int]
) -> tuple[int, int]:
    """Smallest kernel half-size (rows, cols) holding every sample, capped at ``max_radius_cells``."""
    rr = math.floor(float(np.max(np.abs(samples.north_m), initial=0.0)) / cell_size_m + 0.5)
    rc = math.floor(float(np.max(np.abs(samples.east_m), initial=0.0)) / cell_size_m + 0.5)
    return (min(rr, max_radius_cells[0]), min(rc, max_radius_cells[1]))


def _cell_index(
    samples: ImpactSamples, cell_size_m: float, radius: tuple[int, int]
) -> tuple[IntArray, NDArray[np.bool_]]:
    dr = -np.floor(samples.north_m / cell_size_m + 0.5).astype(np.int64)
    dc = np.floor(samples.east_m / cell_size_m + 0.5).astype(np.int64)
    inside = (np.abs(dr) <= radius[0]) & (np.abs(dc) <= radius[1])
    flat = (dr + radius[0]) * (2 * radius[1] + 1) + (dc + radius[1])
    return np.asarray(np.where(inside, flat, 0)), inside


def build_kernel(
    samples: ImpactSamples,
    cell_size_m: float,
    mass_kg: float,
    lethal_area_m2: FloatArray,
    max_radius_cells: tuple[int, int],
) -> ImpactKernel:
    """Histogram ground-frame samples into an :class:`ImpactKernel` (every sample weighs 1/n).

    Parameters
    ----------
    samples : ImpactSamples
        Impacts in the ground frame (after :func:`apply_wind`).
    cell_size_m : float
        The map's cell edge.
    mass_kg : float
        For the impact energy (3.15).
    lethal_area_m2 : array
        A_exp of (3.10) for each sample.
    max_radius_cells : (int, int)
        Largest kernel half-size (rows, cols); typically the map's shape minus one.

    Examples
    --------
    >>> import numpy as np
    >>> z = np.zeros(4)
    >>> s = ImpactSamples(np.array([0., 0., 10., -10.]), z, z + 1, z, z, z + 2, True, True)
    >>> k = build_kernel(s, 10.0, 1.0, z + 1.0, (5, 5))
    >>> k.pdf.tolist(), k.lost_mass
    ([[0.25], [0.5], [0.25]], 0.0)
    """
    if not samples.in_ground_frame:
        raise ValueError("apply the wind first: kernels are built from ground-frame impacts")
    n = samples.n
    radius = kernel_radius_cells(samples, cell_size_m, max_radius_cells)
    shape = (2 * radius[0] + 1, 2 * radius[1] + 1)
    if shape[0] * shape[1] > MAX_KERNEL_CELLS:
        raise ValueError(
            f"kernel of {shape[0]} x {shape[1]} cells exceeds {MAX_KERNEL_CELLS}: "
            "use a larger cell or a smaller max_radius_cells"
        )
    size = shape[0] * shape[1]
    flat, inside = _cell_index(samples, cell_size_m, radius)
    idx = flat[inside]
    w = 1.0 / n

    def per_cell_sum(values: FloatArray | None) -> FloatArray:
        v = None if values is None else values[inside]
        return np.bincount(idx, weights=v, minlength=size).astype(np.float64).reshape(shape)

    count = per_cell_sum(None)
    energy = samples.energy_j(mass_kg)
    angle = samples.angle_rad()
    v_h = np.hypot(samples.v_north_mps, samples.v_east_mps)
    speed = samples.speed_mps()
    with np.errstate(invalid="ignore", divide="ignore"):

        def mean(values: FloatArray) -> FloatArray:
            return np.asarray(np.where(count > 0, per_cell_sum(values) / count, np.nan))

        kernel = ImpactKernel(
            pdf=count * w,
            lethal_pdf_m2=per_cell_sum(np.asarray(lethal_area_m2, dtype=np.float64)) * w,
            mean_angle_rad=mean(angle),
            mean_speed_mps=mean(speed),
            mean_v_horizontal_mps=mean(v_h),
            mean_v_down_mps=mean(samples.v_down_mps),
            mean_energy_j=mean(energy),
            cell_size_m=float(cell_size_m),
            lost_mass=float(1.0 - inside.sum() / n),
            expected_energy_j=float(energy[inside].mean()) if inside.any() else 0.0,
            expected_lethal_area_m2=float(np.asarray(lethal_area_m2)[inside].mean()) if inside.any() else 0.0,
            mean_drop_time_s=float(samples.drop_time_s.mean()),
            n_samples=n,
        )
    return kernel


def pdf_by_wind_slices(
    air_samples: ImpactSamples,
    wind_north_mps: float,
    wind_east_mps: float,
    cell_size_m: float,
    radius_cells: tuple[int, int],
    n_slices: int = 32,
) -> FloatArray:
    """The wind-corrected PDF by the slice sum of (3.7), for a constant wind (a second method).

    The air-frame samples are grouped into ``n_slices`` drop-time slices (equal counts); slice k
    gives the PDF ``M_k`` with weight ``p_k`` and mean drop time ``t_k``; each ``M_k`` is shifted by
    ``wind * t_k`` (bilinear split over the four nearest cells) and ``M = sum_k p_k M_k``.

    Returns
    -------
    ndarray
        PDF on a kernel of half-size ``radius_cells`` (same convention as :class:`ImpactKernel`).
    """
    if air_samples.in_ground_frame:
        raise ValueError("pdf_by_wind_slices needs air-frame samples")
    n = air_samples.n
    order = np.argsort(air_samples.drop_time_s, kind="stable")
    shape = (2 * radius_cells[0] + 1, 2 * radius_cells[1] + 1)
    out = np.zeros(shape)
    r0, c0 = radius_cells
    for chunk in np.array_split(order, n_slices):
        if chunk.size == 0:
            continue
        p_k = chunk.size / n
        t_k = float(air_samples.drop_time_s[chunk].mean())
        dr = -np.floor(air_samples.north_m[chunk] / cell_size_m + 0.5).astype(np.int64)
        dc = np.floor(air_samples.east_m[chunk] / cell_size_m + 0.5).astype(np.int64)
        m_k = np.zeros(shape)
        ok = (np.abs(dr) <= r0) & (np.abs(dc) <= c0)
        np.add.at(m_k, (dr[ok] + r0, dc[ok] + c0), 1.0 / chunk.size)
        # shift by the wind displacement: rows go south, so a north shift is a negative row shift
        shift_r = -wind_north_mps * t_k / cell_size_m
        shift_c = wind_east_mps * t_k / cell_size_m
        out += p_k * _bilinear_shift(m_k, shift_r, shift_c)
    return out


def _bilinear_shift(a: FloatArray, shift_r: float, shift_c: float) -> FloatArray:
    """Shift ``a`` by a fractional number of cells, splitting mass bilinearly (mass outside is lost)."""
    ir, fr = math.floor(shift_r), shift_r - math.floor(shift_r)
    ic, fc = math.floor(shift_c), shift_c - math.floor(shift_c)
    out = np.zeros_like(a)
    for dr, wr in ((ir, 1.0 - fr), (ir + 1, fr)):
        for dc, wc in ((ic, 1.0 - fc), (ic + 1, fc)):
            if wr * wc == 0.0:
                continue
            out += wr * wc * _int_shift(a, dr, dc)
    return out


def _int_shift(a: FloatArray, dr: int, dc: int) -> FloatArray:
    out = np.zeros_like(a)
    nr, nc = a.shape
    if abs(dr) >= nr or abs(dc) >= nc:
        return out
    src_r = slice(max(0, -dr), nr - max(0, dr))
    dst_r = slice(max(0, dr), nr - max(0, -dr))
    src_c = slice(max(0, -dc), nc - max(0, dc))
    dst_c = slice(max(0, dc), nc - max(0, -dc))
    out[dst_r, dst_c] = a[src_r, src_c]
    return out
