"""Poisson surface reconstruction on a regular grid, solved with the FFT (numpy only).

Kazhdan's first Poisson reconstruction ("Reconstruction of solid models from
oriented point sets", SGP 2005; the method behind Kazhdan, Bolitho and Hoppe's
2006 octree version): the oriented points define a vector field ``V`` (each
point's outward normal, weighted by the area it stands for, smoothed by a
Gaussian filter), and the indicator function ``chi`` of the solid is the
solution of ``laplacian(chi) = div(V)``. On a periodic regular grid the
Laplacian is diagonal in Fourier space, so the solve is two FFTs::

    chi_hat(k) = i k . V_hat(k) G(k) / |k|^2        (G: the Gaussian's transform)

with ``V`` pointing into the solid (``grad chi`` does), so ``chi`` is higher
inside. The surface is the level set of ``chi`` at the weighted mean of its
values at the points. The grid is the cloud's bounding box grown by a pad of
empty cells (so the periodic images do not touch), with a cell chosen by
:mod:`meshing.sizing`: about 60 cells across a mug, two FFTs of ~0.2 M cells.

Compared with open3d's screened octree Poisson this has no screening term (the
surface is a little smoother where samples are sparse) and a uniform grid (the
cell is set by the task, not by the sampling density), and it needs nothing
beyond numpy: the open3d import alone takes longer than this whole solve.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["PoissonGrid", "poisson_indicator", "trilinear_splat", "trilinear_sample",
           "DEFAULT_PAD_CELLS", "DEFAULT_SMOOTHING"]

#: Empty cells added on every side of the cloud's bounding box.
DEFAULT_PAD_CELLS = 6
#: Standard deviation (in cells) of the Gaussian that smooths the normal field
#: (on top of the trilinear splat's own one-cell spread). Chosen on generated
#: clouds (tests/meshing/meshing_clouds: a box and a cylinder, 12k points, 0.5
#: and 1.3 mm noise, depths 6 and 7): 0.5 keeps box edges closer (95th
#: percentile error 0.83 mm against 1.10 mm at 1.0, 0.5 mm noise, depth 6) and
#: is as good elsewhere.
DEFAULT_SMOOTHING = 0.5


@dataclass(frozen=True, eq=False)
class PoissonGrid:
    """An implicit surface sampled on a regular grid: ``values > 0`` inside, ``== 0`` on it.

    Attributes
    ----------
    values : (nx, ny, nz) float64
        ``chi - iso`` at the grid nodes.
    origin : (3,) float64
        Position (m) of node ``(0, 0, 0)``.
    cell : float
        Node spacing (m).
    iso : float
        The level of ``chi`` that was subtracted (the mean at the points).
    """

    values: np.ndarray
    origin: np.ndarray
    cell: float
    iso: float

    @property
    def shape(self) -> tuple[int, int, int]:
        return tuple(self.values.shape)


def _corners(xyz: np.ndarray, origin: np.ndarray, cell: float, dims: np.ndarray
             ) -> tuple[np.ndarray, np.ndarray]:
    """Return ``(flat node index (8, n), trilinear weight (8, n))`` of each point's cell corners."""
    g = (xyz - origin) / cell
    base = np.floor(g).astype(np.int64)
    base = np.clip(base, 0, dims - 2)
    f = g - base
    idx = np.empty((8, len(xyz)), dtype=np.int64)
    w = np.empty((8, len(xyz)))
    c = 0
    for dx in (0, 1):
        wx = f[:, 0] if dx else 1.0 - f[:, 0]
        for dy in (0, 1):
            wy = f[:, 1] if dy else 1.0 - f[:, 1]
            for dz in (0, 1):
                wz = f[:, 2] if dz else 1.0 - f[:, 2]
                idx[c] = ((base[:, 0] + dx) * dims[1] + base[:, 1] + dy) * dims[2] \
                    + base[:, 2] + dz
                w[c] = wx * wy * wz
                c += 1
    return idx, w


def trilinear_splat(xyz: np.ndarray, values: np.ndarray, origin: np.ndarray, cell: float,
                    dims: np.ndarray) -> np.ndarray:
    """Return ``(c, nx, ny, nz)``: each point's ``values (n, c)`` spread over the 8 nodes of
    its cell with trilinear weights (the sum over the grid equals the sum over the points)."""
    dims = np.asarray(dims, dtype=np.int64)
    idx, w = _corners(xyz, origin, cell, dims)
    size = int(np.prod(dims))
    flat_idx = idx.ravel()
    out = np.empty((values.shape[1], size))
    for j in range(values.shape[1]):
        out[j] = np.bincount(flat_idx, (w * values[:, j]).ravel(), minlength=size)
    return out.reshape((values.shape[1], *dims))


def trilinear_sample(grid: np.ndarray, xyz: np.ndarray, origin: np.ndarray,
                     cell: float) -> np.ndarray:
    """Return ``(n,)`` trilinear interpolation of a ``(nx, ny, nz)`` grid at ``xyz``."""
    dims = np.asarray(grid.shape, dtype=np.int64)
    idx, w = _corners(xyz, origin, cell, dims)
    return (grid.ravel()[idx] * w).sum(axis=0)


def _fft_size(n: int) -> int:
    """Return the smallest integer >= n whose prime factors are 2, 3 and 5 (fast FFTs)."""
    m = n
    while True:
        k = m
        for p in (2, 3, 5):
            while k % p == 0:
                k //= p
        if k == 1:
            return m
        m += 1


def poisson_indicator(xyz: np.ndarray, normals: np.ndarray, weights: np.ndarray,
                      cell: float, *, pad_cells: int = DEFAULT_PAD_CELLS,
                      smoothing: float = DEFAULT_SMOOTHING) -> PoissonGrid:
    """Return the solid's indicator function, solved on a regular grid by FFT.

    Parameters
    ----------
    xyz : (n, 3) float
        Points (metres).
    normals : (n, 3) float
        Unit normals pointing out of the solid.
    weights : (n,) float
        Surface area each point stands for (any common scale), so that denser
        parts of the scan (overlapping views, nearer the camera) do not pull
        the surface towards them.
    cell : float
        Grid spacing (m).
    pad_cells : int
        Empty cells on each side of the bounding box (>= 3 smoothing widths
        keeps the periodic images apart).
    smoothing : float
        Standard deviation of the Gaussian filter on the normal field, in cells.

    Returns
    -------
    PoissonGrid
        ``values = chi - iso`` with ``iso`` the weighted mean of ``chi`` at the
        points: positive inside, zero on the surface.
    """
    lo = xyz.min(axis=0) - pad_cells * cell
    span = xyz.max(axis=0) + pad_cells * cell - lo
    dims = np.array([_fft_size(int(np.ceil(s / cell)) + 1) for s in span], dtype=np.int64)
    # V points into the solid, where chi rises
    field = trilinear_splat(xyz, -normals * weights[:, None], lo, cell, dims) / cell ** 3
    v_hat = np.fft.rfftn(field, axes=(1, 2, 3))
    kx = 2.0 * np.pi * np.fft.fftfreq(int(dims[0]), d=cell)[:, None, None]
    ky = 2.0 * np.pi * np.fft.fftfreq(int(dims[1]), d=cell)[None, :, None]
    kz = 2.0 * np.pi * np.fft.rfftfreq(int(dims[2]), d=cell)[None, None, :]
    k2 = kx * kx + ky * ky + kz * kz
    gauss = np.exp(-0.5 * k2 * (smoothing * cell) ** 2)
    div_hat = 1j * (kx * v_hat[0] + ky * v_hat[1] + kz * v_hat[2])
    k2[0, 0, 0] = 1.0
    chi_hat = -div_hat * gauss / k2          # laplacian -> -|k|^2
    chi_hat[0, 0, 0] = 0.0
    chi = np.fft.irfftn(chi_hat, s=tuple(int(d) for d in dims), axes=(0, 1, 2))
    iso = float(np.average(trilinear_sample(chi, xyz, lo, cell), weights=weights))
    return PoissonGrid(values=chi - iso, origin=lo, cell=float(cell), iso=iso)
