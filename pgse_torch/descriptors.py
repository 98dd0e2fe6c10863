"""Local intrinsic shape descriptors: the wave kernel signature (WKS).

PGSE's unary (eq. 2 of the paper) compares one number per point, the mean
geodesic distance to the whole surface. It is blind to local shape, so any
near-isometry of the body that keeps distances to the "centre" (the
front/back reversal of a human torso: chest and back are at the same mean
distance) scores as well as the truth. The WKS (Aubry, Schlickewei & Cremers
2011) describes a point by how much of each frequency band of the
Laplace-Beltrami spectrum lives there: it is intrinsic (pose-invariant, like
the geodesics) but sees local shape (a nose, breasts, shoulder blades, a
heel), so it tells the chest from the back while the geodesic terms keep the
global layout.

Computed on the working mesh scaled to unit area (so descriptors compare
across scales): cotangent Laplacian, lumped (barycentric) mass,
``num_eigen`` smallest eigenpairs by shift-invert Lanczos (scipy), energies
log-spaced over the spectrum. Each channel is divided by its area-weighted
mean over the mesh and the log is taken, so :func:`descriptor_distance` is
an RMS of log-ratios (0 at identical points, about 1 between unrelated ones).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import sparse
from scipy.sparse import linalg as splinalg
from threadpoolctl import threadpool_limits

from .errors import MeshError
from .mesh import vertex_areas

__all__ = ["cotangent_laplacian", "laplacian_eigenpairs", "Spectrum", "unit_area_spectrum", "SPECTRUM_SIZE",
           "wave_kernel_signature", "descriptor_distance"]


def cotangent_laplacian(vertices: np.ndarray, faces: np.ndarray):
    """``(W, A)``: the positive semi-definite cotangent stiffness matrix and the lumped mass (diagonal)."""
    v = np.asarray(vertices, np.float64)
    f = np.asarray(faces, np.int64)
    n = len(v)
    rows, cols, vals = [], [], []
    for i in range(3):
        a, b, c = f[:, i], f[:, (i + 1) % 3], f[:, (i + 2) % 3]
        u, w = v[b] - v[a], v[c] - v[a]
        cross = np.linalg.norm(np.cross(u, w), axis=1)
        cot = np.einsum("ij,ij->i", u, w) / np.maximum(cross, 1e-300)
        rows += [b, c]
        cols += [c, b]
        vals += [0.5 * cot, 0.5 * cot]
    rows, cols, vals = np.concatenate(rows), np.concatenate(cols), np.concatenate(vals)
    off = sparse.coo_matrix((-vals, (rows, cols)), shape=(n, n)).tocsr()
    W = off - sparse.diags(np.asarray(off.sum(axis=1)).ravel())
    A = sparse.diags(vertex_areas(v, f))
    return W.tocsr(), A.tocsr()


def laplacian_eigenpairs(vertices: np.ndarray, faces: np.ndarray, num_eigen: int = 100, name: str = "<mesh>"):
    """Smallest ``num_eigen`` eigenpairs of ``W phi = lambda A phi`` (eigenvectors A-orthonormal).

    ARPACK starts from a fixed vector: left to itself it draws its start from a generator whose
    state lives in the process, so the same mesh's eigenvectors would differ in their last bits
    (and in sign) with what the process computed before, and so could a mesh's labels.

    The solve runs with one BLAS thread: ARPACK's BLAS calls (a few vectors of N at a time) are
    too small to share, and OpenBLAS's threads (one per core by default) then spin between them.
    On a 3,000-vertex mesh they took 1.75 s of CPU against 0.11 s for the whole solve on one
    thread, time taken from the rest of a match (the same eigenpairs, bit for bit)."""
    W, A = cotangent_laplacian(vertices, faces)
    n = W.shape[0]
    k = min(num_eigen, n - 2)
    if k < 2:
        raise MeshError(name, f"too few vertices ({n}) for a Laplacian spectrum")
    try:
        v0 = np.random.default_rng(0).uniform(-1.0, 1.0, n)
        with threadpool_limits(1, user_api="blas"):  # see below
            lam, phi = splinalg.eigsh(W, k=k, M=A, sigma=-1e-8, which="LM", v0=v0)
    except (RuntimeError, splinalg.ArpackError) as exc:  # singular factor: degenerate mesh
        raise MeshError(name, f"Laplacian eigenproblem failed ({exc})") from exc
    order = np.argsort(lam)
    return np.maximum(lam[order], 0.0), phi[:, order]


#: Laplace-Beltrami eigenpairs computed per mesh (the WKS's and the spectral refinement's basis)
SPECTRUM_SIZE = 100


@dataclass
class Spectrum:
    """The smallest eigenpairs of a mesh scaled to unit area.

    Attributes:
        values: ``(k,) float64`` eigenvalues, ascending (the first is 0).
        vectors: ``(N, k) float64`` eigenfunctions, orthonormal under ``mass``.
        mass: ``(N,) float64`` lumped vertex areas of the unit-area mesh.
    """

    values: np.ndarray
    vectors: np.ndarray
    mass: np.ndarray


def unit_area_spectrum(vertices: np.ndarray, faces: np.ndarray, num_eigen: int = SPECTRUM_SIZE,
                       name: str = "<mesh>") -> Spectrum:
    """The :class:`Spectrum` of the mesh translated to its centroid and scaled to unit area."""
    v = np.asarray(vertices, np.float64)
    f = np.asarray(faces, np.int64)
    area = vertex_areas(v, f)
    total = float(area.sum())
    if not total > 0:
        raise MeshError(name, "mesh has zero area")
    v = (v - v.mean(axis=0)) / np.sqrt(total)  # unit area: spectra compare across scales
    lam, phi = laplacian_eigenpairs(v, f, num_eigen, name)
    return Spectrum(lam, phi, area / total)


def wave_kernel_signature(vertices: np.ndarray, faces: np.ndarray, num_eigen: int = SPECTRUM_SIZE,
                          num_energies: int = 32, variance: float = 6.0, name: str = "<mesh>",
                          spectrum: Spectrum | None = None) -> np.ndarray:
    """``(N, num_energies) float32`` log-normalized WKS of every vertex (see the module docstring);
    ``spectrum``: the mesh's :func:`unit_area_spectrum`, if already computed."""
    if spectrum is None:
        spectrum = unit_area_spectrum(vertices, faces, num_eigen, name)
    lam, phi = spectrum.values[1:], spectrum.vectors[:, 1:]  # the constant eigenfunction carries no information
    loge = np.log(np.maximum(lam, 1e-12))
    e = np.linspace(loge[0], loge[-1] / 1.02, num_energies)
    sigma = (e[1] - e[0]) * variance
    weights = np.exp(-((e[:, None] - loge[None, :]) ** 2) / (2 * sigma * sigma))  # (E, k)
    wks = (phi * phi) @ weights.T / weights.sum(axis=1)[None, :]
    a = spectrum.mass
    mean = (a[:, None] * wks).sum(axis=0)
    return np.log(np.maximum(wks, 1e-12) / np.maximum(mean, 1e-12)[None, :]).astype(np.float32)


def descriptor_distance(dx, dz):
    """RMS difference over channels, broadcasting over leading dims (numpy or torch)."""
    return (((dx - dz) ** 2).mean(-1)) ** 0.5
