# SPDX-License-Identifier: GPL-3.0-or-later
"""Ground-truth texture filter: the exact Gaussian footprint integral of a box-reconstructed texture.

This is the test oracle every fast filter is measured against, so it favours
precision over speed. The pixel is an isotropic, untruncated screen-space
Gaussian N(0, sigma^2 I); in texture space it is N(t0, Sigma), Sigma = sigma^2 J J^T.
The texture is piecewise constant (nearest texel, Cycles' "Closest"), so the
integral is a sum over texel cells of value x cell probability, and each cell
probability is a rectangle probability of a bivariate normal.

Two exact evaluations are used:

- *grid*: the bivariate normal CDF on the cell corners covering t0 +- 8.5
  standard deviations per axis, cell probabilities by 2D differencing (neglected
  mass < 1e-16). For "clip" and "extend" the grid is clamped to the texture (with
  infinite outer corners for "extend"), so its size is bounded by the texture.
- *fourier*: for the periodic modes ("repeat", "mirror") the folded Gaussian is a
  Fourier series (Poisson summation) whose coefficients decay as
  exp(-2 pi^2 f^T Sigma f); wide footprints need few terms where the grid would
  need millions of corners.

Limits: a footprint whose grid exceeds ``MAX_CORNERS`` and whose Fourier series
exceeds ``MAX_FOURIER_TERMS`` (only long, thin footprints in periodic modes)
raises ValueError naming both sizes.
"""

import numpy as np
from numpy.polynomial.legendre import leggauss
from scipy.special import ndtr, ndtri

from . import reconstruction as reconstruction_module
from .wrap import check as check_wrap
from .wrap import wrap_index

#: Half-width of the integration box in standard deviations per axis:
#: 4 * Phi(-8.5) < 1e-16 of the mass lies outside it.
RADIUS_SIGMAS = 8.5
#: Largest corner grid one footprint may need (about 11585^2).
MAX_CORNERS = 2**27
#: Largest number of Fourier terms one footprint may need.
MAX_FOURIER_TERMS = 2**24
#: Fourier terms below exp(-FOURIER_CUTOFF) of the mean are dropped.
FOURIER_CUTOFF = 40.0

_TWO_PI = 2.0 * np.pi
# Genz's BVND: the negative halves of the 6-, 12- and 20-point Gauss-Legendre
# rules (the positive halves enter through the sign flips in the sums).
_GL = [tuple(a[: n // 2] for a in leggauss(n)) for n in (6, 12, 20)]
# Corner tiles: at most this many corners per axis, at most _BATCH corners per batch.
_TILE = 1024
_BATCH = 1 << 19
_PAD_SIZES = np.unique(np.round(2.0 ** (np.arange(1, 41) / 4.0)).astype(np.int64))
_PAD_SIZES = np.append(_PAD_SIZES[_PAD_SIZES < _TILE], _TILE)


def _branch(r):
    """Genz's rule choice by |rho|: 0, 1, 2 = 6/12/20-point Drezner-Wesolowsky, 3 = |rho| >= 0.925."""
    a = np.abs(r)
    return np.where(a < 0.3, 0, np.where(a < 0.75, 1, np.where(a < 0.925, 2, 3)))


def _bvnu_finite(h, k, r, branch):
    """P(X > h, Y > k) for finite h, k and one branch (Genz's BVND); r broadcasts against h, k."""
    r = np.asarray(r, dtype=np.float64)
    if branch < 3:
        x, w = _GL[branch]
        hk = h * k
        hs = (h * h + k * k) * 0.5
        asr = np.arcsin(r)
        total = 0.0
        for xi, wi in zip(x, w):
            for node in (xi, -xi):
                sn = np.sin(asr * (node + 1.0) * 0.5)
                total = total + wi * np.exp((sn * hk - hs) / (1.0 - sn * sn))
        return total * asr / (2.0 * _TWO_PI) + ndtr(-h) * ndtr(-k)

    x, w = _GL[2]
    negative = r < 0
    k = np.where(negative, -k, k)
    hk = h * k
    inner = np.abs(r) < 1.0
    as_ = np.where(inner, (1.0 - r) * (1.0 + r), 1.0)
    a = np.sqrt(as_)
    bs = (h - k) ** 2
    c = (4.0 - hk) / 8.0
    d = (12.0 - hk) / 16.0
    bvn = a * np.exp(-(bs / as_ + hk) * 0.5) * (
        1.0 - c * (bs - as_) * (1.0 - d * bs / 5.0) / 3.0 + c * d * as_ * as_ / 5.0
    )
    safe = hk > -160.0
    b = np.sqrt(bs)
    tail = np.exp(-np.where(safe, hk, 0.0) * 0.5) * np.sqrt(_TWO_PI) * ndtr(-b / a) * b
    bvn = bvn - np.where(safe, tail * (1.0 - c * bs * (1.0 - d * bs / 5.0) / 3.0), 0.0)
    a = a * 0.5
    with np.errstate(divide="ignore"):
        for xi, wi in zip(x, w):
            xs = (a * (xi + 1.0)) ** 2
            rs = np.sqrt(1.0 - xs)
            bvn = bvn + a * wi * (
                np.exp(-bs / (2.0 * xs) - hk / (1.0 + rs)) / rs
                - np.exp(-(bs / xs + hk) * 0.5) * (1.0 + c * xs * (1.0 + d * xs))
            )
            xs = as_ * (1.0 - xi) ** 2 / 4.0
            rs = np.sqrt(1.0 - xs)
            # One exponent for the product, so that very negative hk cannot overflow.
            decay = -(bs / xs + hk) * 0.5
            bvn = bvn + a * wi * (
                np.exp(decay - hk * (1.0 - rs) / (2.0 * (1.0 + rs))) / rs
                - np.exp(decay) * (1.0 + c * xs * (1.0 + d * xs))
            )
    bvn = np.where(inner, -bvn / _TWO_PI, 0.0)
    positive = bvn + ndtr(-np.maximum(h, k))
    between = np.where(h < 0, ndtr(k) - ndtr(h), ndtr(-h) - ndtr(-k))
    return np.where(negative, -bvn + np.where(k > h, between, 0.0), positive)


def _bvnl(h, k, r, branch):
    """P(X < h, Y < k) for one branch, with h, k allowed to be +-inf (degenerate axes, open edges)."""
    finite = np.isfinite(h) & np.isfinite(k)
    value = _bvnu_finite(np.where(finite, -h, 0.0), np.where(finite, -k, 0.0), r, branch)
    if finite.all():
        return value
    edge = np.where((h == -np.inf) | (k == -np.inf), 0.0, np.where(h == np.inf, ndtr(k), ndtr(h)))
    return np.where(finite, value, edge)


def bvn_cdf(h, k, rho):
    """Bivariate standard-normal CDF P(X < h, Y < k), corr(X, Y) = rho, to about 1e-15.

    Genz's BVND (Drezner-Wesolowsky with 6/12/20-point Gauss-Legendre rules by
    |rho|, and the asymptotic expansion for |rho| >= 0.925, exact at |rho| = 1).
    Arguments broadcast; h and k may be +-inf.
    """
    h, k, rho = np.broadcast_arrays(*(np.asarray(a, dtype=np.float64) for a in (h, k, rho)))
    if np.isnan(h).any() or np.isnan(k).any() or not np.all(np.abs(rho) <= 1.0):
        raise ValueError("bvn_cdf needs h, k not NaN and rho in [-1, 1]")
    out = np.empty(h.shape)
    branch = _branch(rho)
    for b in range(4):
        sel = branch == b
        if sel.any():
            out[sel] = _bvnl(h[sel], k[sel], rho[sel], b)
    return out


def bvn_rectangle(lower, upper, rho):
    """P(lower < (X, Y) < upper) for a standard bivariate normal; lower, upper (..., 2)."""
    lower = np.asarray(lower, dtype=np.float64)
    upper = np.asarray(upper, dtype=np.float64)
    p = (
        bvn_cdf(upper[..., 0], upper[..., 1], rho)
        - bvn_cdf(lower[..., 0], upper[..., 1], rho)
        - bvn_cdf(upper[..., 0], lower[..., 1], rho)
        + bvn_cdf(lower[..., 0], lower[..., 1], rho)
    )
    return np.maximum(p, 0.0)


def _standardise(corners, mean, std):
    """(corner - mean) / std, or +-inf on a zero-width axis (X = mean lies in cell floor(mean))."""
    with np.errstate(divide="ignore", invalid="ignore"):
        z = (corners - mean) / std
    step = np.where(corners > mean, np.inf, -np.inf)
    return np.where(std > 0, z, step)


def _moments(J, sigma_px):
    """Per-axis standard deviations and correlation of N(t0, sigma^2 J J^T), exact rank-1 detection."""
    a, b = J[:, 0, :], J[:, 1, :]
    na, nb = np.hypot(a[:, 0], a[:, 1]), np.hypot(b[:, 0], b[:, 1])
    cov = a[:, 0] * b[:, 0] + a[:, 1] * b[:, 1]
    det = a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]
    both = (na > 0) & (nb > 0)
    with np.errstate(divide="ignore", invalid="ignore"):
        rho = np.clip(np.where(both, cov / (na * nb), 0.0), -1.0, 1.0)
    # A determinant at rounding level is a line: snap to |rho| = 1 exactly.
    line = both & (np.abs(det) <= 8.0 * np.finfo(float).eps * na * nb)
    rho = np.where(line, np.sign(cov), rho)
    return sigma_px * na, sigma_px * nb, rho


def _cell_range(mean, std, size, wrap):
    """First and last cell index of the integration box per footprint, clamped for clip/extend."""
    lo = np.floor(mean - RADIUS_SIGMAS * std)
    hi = np.floor(mean + RADIUS_SIGMAS * std)
    if wrap in ("clip", "extend"):
        lo, hi = np.clip(lo, 0, size - 1), np.clip(hi, 0, size - 1)
    return lo.astype(np.int64), hi.astype(np.int64)


def _wrap_index(i, size, wrap):
    """Texel index for integer cell index i, and validity (False outside the texture for clip)."""
    index = wrap_index(i, size, wrap)
    if wrap != "clip":
        return index, None
    valid = index >= 0
    return np.where(valid, index, 0), valid


def _corners(lo, n, size, wrap):
    """Corner coordinates lo .. lo + n - 1 with the texture's outer edges open for extend."""
    c = (lo[:, None] + np.arange(n)).astype(np.float64)
    if wrap == "extend":
        c[c <= 0] = -np.inf
        c[c >= size] = np.inf
    return c


def _pad(n):
    """Smallest allowed padded size >= n: few distinct batch shapes, < 19% padding."""
    return int(_PAD_SIZES[np.searchsorted(_PAD_SIZES, n)])


def _grid_tasks(nx, ny):
    """Split each footprint's corner grid into overlapping tiles of at most _TILE corners per axis."""
    tasks = []
    for f in range(len(nx)):
        xs = range(0, max(nx[f] - 1, 1), _TILE - 1)
        ys = range(0, max(ny[f] - 1, 1), _TILE - 1)
        for y0 in ys:
            for x0 in xs:
                tasks.append((f, x0, min(_TILE, nx[f] - x0), y0, min(_TILE, ny[f] - y0)))
    return np.array(tasks, dtype=np.int64).reshape(-1, 5)


def _grid_weights(tasks, geo, wrap, shape):
    """Yield (task rows, cell weights (B, ny-1, nx-1), texel rows, texel cols) per batch of tiles.

    Tiles are grouped by Genz branch and padded size so that rho stays one value
    per footprint (the Gauss-Legendre sines are computed once per footprint).
    """
    (mx, sx, lox, my, sy, loy, rho) = geo
    height, width = shape
    f, x0, nx, y0, ny = tasks.T
    padx = np.array([_pad(n) for n in nx])
    pady = np.array([_pad(n) for n in ny])
    key = np.stack([_branch(rho[f]), padx, pady], axis=1)
    groups, inverse = np.unique(key, axis=0, return_inverse=True)
    for g, (branch, px, py) in enumerate(groups):
        members = np.flatnonzero(inverse.ravel() == g)
        step = max(1, _BATCH // int(px * py))
        for s in range(0, len(members), step):
            m = members[s : s + step]
            fm = f[m]
            # Pad by repeating the last corner: zero-width cells of weight exactly 0.
            ix = np.minimum(np.arange(px), nx[m, None] - 1)
            iy = np.minimum(np.arange(py), ny[m, None] - 1)
            cx = _corners(lox[fm] + x0[m], int(nx[m].max()), width, wrap)
            cy = _corners(loy[fm] + y0[m], int(ny[m].max()), height, wrap)
            cx = np.take_along_axis(cx, ix, axis=1)
            cy = np.take_along_axis(cy, iy, axis=1)
            h = _standardise(cx, mx[fm, None], sx[fm, None])
            k = _standardise(cy, my[fm, None], sy[fm, None])
            F = _bvnl(h[:, None, :], k[:, :, None], rho[fm, None, None], int(branch))
            w = F[:, 1:, 1:] - F[:, :-1, 1:] - F[:, 1:, :-1] + F[:, :-1, :-1]
            cols, vx = _wrap_index(lox[fm, None] + x0[m, None] + ix[:, :-1], width, wrap)
            rows, vy = _wrap_index(loy[fm, None] + y0[m, None] + iy[:, :-1], height, wrap)
            if vx is not None:
                w = w * (vy[:, :, None] & vx[:, None, :])
            yield m, w, rows, cols


def gaussian_cell_weights(t0, cov, radius=RADIUS_SIGMAS):
    """Probabilities of the texel cells under N(t0, cov), on the box t0 +- radius std per axis.

    Returns (i0, j0, w): w[r, c] is the probability of cell (column i0 + c, row j0 + r).
    Rank-deficient cov is fine (a line, or a point: weight 1 on the cell holding t0).
    """
    t0 = np.asarray(t0, dtype=np.float64).reshape(2)
    cov = np.asarray(cov, dtype=np.float64).reshape(2, 2)
    if not (np.isfinite(t0).all() and np.isfinite(cov).all()):
        raise ValueError("gaussian_cell_weights needs finite t0 and cov")
    sx, sy = np.sqrt(max(cov[0, 0], 0.0)), np.sqrt(max(cov[1, 1], 0.0))
    rho = float(np.clip(cov[0, 1] / (sx * sy), -1.0, 1.0)) if sx > 0 and sy > 0 else 0.0
    lo = np.floor(t0 - radius * np.array([sx, sy])).astype(np.int64)
    hi = np.floor(t0 + radius * np.array([sx, sy])).astype(np.int64)
    n = hi - lo + 2
    if n[0] * n[1] > MAX_CORNERS:
        raise ValueError(f"footprint needs a {n[0]} x {n[1]} corner grid, above MAX_CORNERS={MAX_CORNERS}")
    cx = np.arange(lo[0], hi[0] + 2, dtype=np.float64)
    cy = np.arange(lo[1], hi[1] + 2, dtype=np.float64)
    h = _standardise(cx, t0[0], sx)
    k = _standardise(cy, t0[1], sy)
    F = _bvnl(h[None, :], k[:, None], rho, int(_branch(rho)))
    w = F[1:, 1:] - F[:-1, 1:] - F[1:, :-1] + F[:-1, :-1]
    return int(lo[0]), int(lo[1]), w


def _fourier_metric(sxx, syy, sxy, period):
    """Sigma in period units, (m00, m11, m01), and q: terms with f^T M f > q are dropped."""
    pw, ph = period
    return sxx / pw**2, syy / ph**2, sxy / (pw * ph), FOURIER_CUTOFF / (2.0 * np.pi**2)


def _fourier_count(sxx, syy, sxy, period):
    """Estimated Fourier terms of the folded Gaussian: lattice points in the ellipse f^T M f <= q."""
    m00, m11, m01, q = _fourier_metric(sxx, syy, sxy, period)
    det = m00 * m11 - m01**2
    with np.errstate(divide="ignore", invalid="ignore"):
        count = np.pi * q / np.sqrt(det) + 2.0 * (np.sqrt(q * m11 / det) + np.sqrt(q * m00 / det)) + 1.0
    return np.where(det > 0, count, np.inf)


def _fourier_value(that, period, t0, sxx, syy, sxy, boxes=1):
    """Exact filtered value of one footprint on a periodic texture from its inverse DFT ``that``.

    ``boxes``: the reconstruction kernel is that many unit boxes convolved per axis
    (1 cells, 2 bilinear, 4 cubic B-spline), whose transform is sinc^boxes."""
    pw, ph = period
    m00, m11, m01, q = _fourier_metric(sxx, syy, sxy, period)
    det = m00 * m11 - m01**2
    amax = int(np.floor(np.sqrt(q * m11 / det)))
    a = np.arange(-amax, amax + 1)
    disc = np.sqrt(np.maximum((m01 * a) ** 2 - m11 * (m00 * a * a - q), 0.0))
    bmin = np.ceil((-m01 * a - disc) / m11).astype(np.int64)
    bmax = np.floor((-m01 * a + disc) / m11).astype(np.int64)
    counts = np.maximum(bmax - bmin + 1, 0)
    total = np.zeros(that.shape[-1], dtype=np.complex128)
    ends = np.cumsum(counts)
    chunk_edges = np.searchsorted(ends, np.arange(0, ends[-1], 1 << 18), side="right")
    for lo, hi in zip(chunk_edges, np.append(chunk_edges[1:], len(a))):
        c = counts[lo:hi]
        aa = np.repeat(a[lo:hi], c)
        bb = np.repeat(bmin[lo:hi] - np.concatenate([[0], np.cumsum(c)[:-1]]), c) + np.arange(c.sum())
        fx, fy = aa / pw, bb / ph
        decay = np.exp(-2.0 * np.pi**2 * (m00 * aa * aa + 2.0 * m01 * aa * bb + m11 * bb * bb))
        phase = np.exp(1j * np.pi * ((fx + fy) - 2.0 * (fx * t0[0] + fy * t0[1])))
        coef = decay * (np.sinc(fx) * np.sinc(fy)) ** boxes * phase
        total += coef @ that[np.mod(bb, ph), np.mod(aa, pw)]
    return total.real


def _line_value(texture, t0, sx, sy, rho, wrap):
    """Exact filtered value along a rank-1 footprint t0 + v z, z ~ N(0, 1), v = (sx, +-sy).

    Between consecutive crossings of the line with the texel grid the line stays
    in one cell, whose probability is Phi(z_next) - Phi(z); far tails (|z| > 8.5)
    join the end cells. Exact and linear in the footprint length.
    """
    height, width = texture.shape[:2]
    v = np.array([sx, rho * sy if sx > 0 else sy])
    cuts = [np.array([-np.inf, np.inf])]
    for axis in (0, 1):
        if v[axis] != 0:
            reach = RADIUS_SIGMAS * abs(v[axis])
            edges = np.arange(np.ceil(t0[axis] - reach), np.floor(t0[axis] + reach) + 1)
            cuts.append((edges - t0[axis]) / v[axis])
    z = np.unique(np.concatenate(cuts))
    inner = z[1:-1]
    if len(inner):
        mid = np.concatenate([[inner[0] - 1.0], 0.5 * (inner[1:] + inner[:-1]), [inner[-1] + 1.0]])
    else:
        mid = np.zeros(1)
    p = t0 + mid[:, None] * v
    cols, vx = _wrap_index(np.floor(p[:, 0]).astype(np.int64), width, wrap)
    rows, vy = _wrap_index(np.floor(p[:, 1]).astype(np.int64), height, wrap)
    w = np.diff(ndtr(z))
    if vx is not None:
        w = w * (vx & vy)
    return w @ texture[rows, cols]


def _periodic_tile(texture, wrap):
    """One period of the wrapped texture: itself for repeat, the 2H x 2W mirrored tile for mirror."""
    if wrap == "repeat":
        return texture
    tile = np.concatenate([texture, texture[::-1]], axis=0)
    return np.concatenate([tile, tile[:, ::-1]], axis=1)


def _covariance(J, sigma_px):
    """Entries (xx, yy, xy) of each footprint's texel-space covariance sigma^2 J J^T."""
    sigma2 = sigma_px**2
    return (sigma2 * np.einsum("nj,nj->n", J[:, 0], J[:, 0]),
            sigma2 * np.einsum("nj,nj->n", J[:, 1], J[:, 1]),
            sigma2 * np.einsum("nj,nj->n", J[:, 0], J[:, 1]))


def _check_inputs(texture, t0, J, sigma_px, wrap):
    texture = np.asarray(texture, dtype=np.float64)
    if texture.ndim == 2:
        texture = texture[:, :, None]
    t0 = np.asarray(t0, dtype=np.float64).reshape(-1, 2)
    J = np.asarray(J, dtype=np.float64).reshape(-1, 2, 2)
    if texture.ndim != 3 or min(texture.shape) == 0:
        raise ValueError(f"texture must be H x W x C, got shape {texture.shape}")
    if len(t0) != len(J):
        raise ValueError(f"t0 has {len(t0)} footprints but J has {len(J)}")
    check_wrap(wrap)
    for name, arr in (("texture", texture), ("t0", t0), ("J", J), ("sigma_px", np.asarray(sigma_px))):
        if not np.isfinite(arr).all():
            raise ValueError(f"{name} contains NaN or Inf; the exact filter needs finite input")
    if sigma_px < 0:
        raise ValueError(f"sigma_px must be >= 0, got {sigma_px}")
    return texture, t0, J


def exact_filter(texture, t0, J, sigma_px=0.5, wrap="repeat", method="auto",
                 reconstruction="closest"):
    """Exact Gaussian-footprint filter of a reconstructed texture, (N, C) float64.

    ``reconstruction`` is how the texture is read between texel centres, as Blender's
    Image Texture node interpolates: "closest" (texel cells), "linear" (bilinear) or
    "cubic" (Cycles' cubic B-spline; Smart is the same). ``method`` is "auto" (the
    cheaper exact evaluation per footprint), "grid" or "fourier" (periodic wraps
    only); forcing one is for cross-checks. Smooth reconstructions have their own two
    (``_smooth_filter``): "grid" forces Gauss-Legendre panels, "fourier" the series
    (any wrap).
    """
    texture, t0, J = _check_inputs(texture, t0, J, sigma_px, wrap)
    if method not in ("auto", "grid", "fourier"):
        raise ValueError(f"method must be 'auto', 'grid' or 'fourier', got {method!r}")
    reconstruction_module.check(reconstruction)
    if reconstruction != "closest":
        return _smooth_filter(texture, t0, J, sigma_px, wrap,
                              reconstruction_module.BOXES[reconstruction], method)
    height, width, channels = texture.shape
    sx, sy, rho = _moments(J, sigma_px)
    lox, hix = _cell_range(t0[:, 0], sx, width, wrap)
    loy, hiy = _cell_range(t0[:, 1], sy, height, wrap)
    nx, ny = hix - lox + 2, hiy - loy + 2
    corners = nx.astype(np.float64) * ny
    out = np.zeros((len(t0), channels))

    periodic = wrap in ("repeat", "mirror")
    scale = 2 if wrap == "mirror" else 1
    period = (scale * width, scale * height)
    sxx, syy, sxy = _covariance(J, sigma_px)
    terms = _fourier_count(sxx, syy, sxy, period) if periodic else np.full(len(t0), np.inf)
    if method == "fourier":
        if not periodic:
            raise ValueError(f"the fourier method needs a periodic wrap, not {wrap!r}")
        use_fourier = np.ones(len(t0), dtype=bool)
    elif method == "grid":
        use_fourier = np.zeros(len(t0), dtype=bool)
    else:
        use_fourier = terms < corners
    # Rank 1 (a line): exact and cheap along the line, unless the grid is forced.
    use_line = ((np.abs(rho) == 1.0) | ((sx > 0) != (sy > 0))) & (method == "auto")
    use_fourier &= ~use_line
    too_big = np.where(use_fourier, terms > MAX_FOURIER_TERMS, corners > MAX_CORNERS) & ~use_line
    if too_big.any():
        f = int(np.flatnonzero(too_big)[0])
        raise ValueError(
            f"footprint {f} is too large to integrate: a {nx[f]} x {ny[f]} corner grid "
            f"(limit MAX_CORNERS={MAX_CORNERS}) or ~{terms[f]:.3g} Fourier terms "
            f"(limit MAX_FOURIER_TERMS={MAX_FOURIER_TERMS})"
        )

    if use_fourier.any():
        that = np.fft.ifft2(_periodic_tile(texture, wrap), axes=(0, 1))
        for f in np.flatnonzero(use_fourier):
            out[f] = _fourier_value(that, period, t0[f], sxx[f], syy[f], sxy[f])

    for f in np.flatnonzero(use_line):
        out[f] = _line_value(texture, t0[f], sx[f], sy[f], rho[f], wrap)

    grid = np.flatnonzero(~use_fourier & ~use_line)
    if len(grid):
        geo = (t0[:, 0], sx, lox, t0[:, 1], sy, loy, rho)
        tasks = _grid_tasks(nx[grid], ny[grid])
        tasks[:, 0] = grid[tasks[:, 0]]
        for m, w, rows, cols in _grid_weights(tasks, geo, wrap, (height, width)):
            texels = texture[rows[:, :, None], cols[:, None, :]]
            np.add.at(out, tasks[m, 0], np.einsum("byx,byxc->bc", w, texels))
    return out


def _smooth_filter(texture, t0, J, sigma_px, wrap, boxes, method="auto"):
    """Exact filter of a bilinear or B-spline reconstruction, (N, C).

    Per footprint the cheaper of two evaluations exact to about 1e-13:
    - *panels*: the reconstruction is a polynomial between texel centres, so the
      8.5-sigma box splits at those lines into panels where the integrand is a
      Gaussian times a polynomial, each integrated by a Gauss-Legendre rule that
      resolves the Gaussian's minor deviation (cheap for small footprints);
    - *fourier*: the series of ``_fourier_value`` with sinc^boxes. Extend and clip
      are made periodic by padding the texture (edge texels repeated, or zeros) past
      every footprint's 8.5-sigma box and its reconstruction's reach: what wraps
      around lies beyond 8.5 standard deviations (below 1e-16 of the mass).
    """
    height, width, channels = texture.shape
    sxx, syy, sxy = _covariance(J, sigma_px)
    half = RADIUS_SIGMAS * np.sqrt(np.stack([sxx, syy], axis=1))
    minor = np.sqrt(np.maximum(0.5 * (sxx + syy) - np.hypot(0.5 * (sxx - syy), sxy), 0.0))
    # nodes per panel and axis: the panel's width over the minor deviation, twice
    nodes = 6 + np.ceil(2.0 * np.minimum(1.0, 2 * half.max(axis=1)) / np.maximum(minor, 1e-300))
    panels = np.floor(t0 + half + 0.5) - np.floor(t0 - half + 0.5) + 1
    grid_cost = np.where(nodes <= _MAX_PANEL_NODES, panels.prod(axis=1) * nodes**2, np.inf)

    if wrap in ("repeat", "mirror"):
        tile, origin = _periodic_tile(texture, wrap), np.zeros(2)
    else:
        reach = half + boxes
        lo = np.floor(np.minimum((t0 - reach).min(axis=0), 0.0)).astype(np.int64) - 1
        hi = np.ceil(np.maximum((t0 + reach).max(axis=0), [width, height])).astype(np.int64) + 1
        pad = ((-lo[1], hi[1] - height), (-lo[0], hi[0] - width), (0, 0))
        tile = np.pad(texture, pad, mode="edge" if wrap == "extend" else "constant")
        origin = -lo.astype(np.float64)
    period = (tile.shape[1], tile.shape[0])
    terms = _fourier_count(sxx, syy, sxy, period)
    use_fourier = {"auto": terms < grid_cost, "fourier": np.ones(len(t0), dtype=bool),
                   "grid": np.zeros(len(t0), dtype=bool)}[method]
    cost = np.where(use_fourier, terms / MAX_FOURIER_TERMS, grid_cost / MAX_CORNERS)
    if (cost > 1).any():
        f = int(np.flatnonzero(cost > 1)[0])
        raise ValueError(f"footprint {f} is too large to integrate: {grid_cost[f]:.3g} panel "
                         f"nodes (limit MAX_CORNERS={MAX_CORNERS}) or ~{terms[f]:.3g} Fourier "
                         f"terms (limit MAX_FOURIER_TERMS={MAX_FOURIER_TERMS})")
    out = np.zeros((len(t0), channels))
    if use_fourier.any():
        that = np.fft.ifft2(tile, axes=(0, 1))
        for f in np.flatnonzero(use_fourier):
            out[f] = _fourier_value(that, period, t0[f] + origin, sxx[f], syy[f], sxy[f], boxes)
    for f in np.flatnonzero(~use_fourier):
        out[f] = _panel_value(texture, t0[f], half[f], (sxx[f], syy[f], sxy[f]), int(nodes[f]),
                              wrap, boxes)
    return out


#: Gauss-Legendre nodes per panel and axis, at most (panels: see ``_smooth_filter``).
_MAX_PANEL_NODES = 256


def _panel_nodes(lo, hi, n):
    """Gauss-Legendre nodes and weights on [lo, hi] split at the texel centres k + 0.5."""
    cuts = np.arange(np.floor(lo - 0.5) + 1.5, hi, 1.0)
    edges = np.concatenate([[lo], cuts[cuts > lo], [hi]])
    x, w = leggauss(n)
    mid, span = 0.5 * (edges[1:] + edges[:-1]), 0.5 * np.diff(edges)
    return (mid[:, None] + span[:, None] * x).ravel(), (span[:, None] * w).ravel()


def _panel_value(texture, t0, half, cov, n, wrap, boxes):
    """Filtered value of one footprint by Gauss-Legendre panels (see ``_smooth_filter``)."""
    sxx, syy, sxy = cov
    height, width = texture.shape[:2]
    (x, wx), (y, wy) = (_panel_nodes(t0[a] - half[a], t0[a] + half[a], n) for a in (0, 1))
    dx, dy = np.meshgrid(x - t0[0], y - t0[1], indexing="xy")
    det = sxx * syy - sxy * sxy
    density = np.exp(-0.5 * (syy * dx * dx - 2 * sxy * dx * dy + sxx * dy * dy) / det)
    density *= np.outer(wy, wx) / (2.0 * np.pi * np.sqrt(det))
    name = {2: "linear", 4: "cubic"}[boxes]
    (fx, ax), (fy, ay) = reconstruction_module.weights(x, name), reconstruction_module.weights(y, name)
    value = np.zeros(texture.shape[2])
    for b in range(ay.shape[1]):
        rows, valid_y = _wrap_index(fy + b, height, wrap)
        for a in range(ax.shape[1]):
            cols, valid_x = _wrap_index(fx + a, width, wrap)
            texels = texture[rows[:, None], cols[None, :]]
            if valid_x is not None:
                texels = texels * (valid_y[:, None] & valid_x[None, :])[..., None]
            value += np.einsum("yx,yxc->c", density * np.outer(ay[:, b], ax[:, a]), texels)
    return value


def supersampled_filter(texture, t0, J, sigma_px=0.5, wrap="repeat", n=256):
    """Brute-force cross-check of exact_filter: n x n Gaussian-stratified samples, equal weights.

    q_k = sigma * Phi^-1((k + 0.5) / n) per axis, p = t0 + J q, nearest texel with
    wrapping, mean. Deliberately simple; its error shrinks like 1/n.
    """
    texture, t0, J = _check_inputs(texture, t0, J, sigma_px, wrap)
    height, width, channels = texture.shape
    flat = texture.reshape(-1, channels)
    q = sigma_px * ndtri((np.arange(n) + 0.5) / n)
    out = np.empty((len(t0), channels))
    step = max(1, (1 << 20) // (n * n))
    for s in range(0, len(t0), step):
        f = slice(s, s + step)
        # The sample grid is separable: p[f, j, i] = t0 + J[:, 0] q[i] + J[:, 1] q[j].
        px = (t0[f, 0, None, None] + J[f, 0, 0, None, None] * q) + J[f, 0, 1, None, None] * q[:, None]
        py = (t0[f, 1, None, None] + J[f, 1, 0, None, None] * q) + J[f, 1, 1, None, None] * q[:, None]
        cols, vx = _wrap_index(np.floor(px).astype(np.int64), width, wrap)
        rows, vy = _wrap_index(np.floor(py).astype(np.int64), height, wrap)
        values = np.take(flat, rows * width + cols, axis=0)
        if vx is not None:
            values = values * (vx & vy)[..., None]
        out[f] = values.mean(axis=(1, 2))
    return out
