"""Chunked, coarse-to-fine marching of secondary rays (``raymarch.render_rays``' inner loop).

A ray o + t·d on the plane z = c has K samples t_k = k·h (h = far / K) and renders (module
docstring of ``raymarch``)::

    depth = h · Σ_{k=1}^{K} T_k,    T_k = exp(−Σ_{j<k} ρ_j Δ_j)

**Fine pass.** Samples are taken ``chunk`` at a time as (samples, rays) arrays; a ray whose
transmittance T has fallen below ε leaves between chunks. The terms it did not march are
extrapolated as if the density stayed at its last sample's, a geometric series: h·T / (1 − e^−τ)
for that sample's optical depth τ, at most T times the distance left. Its depth is then within
ε·far of the full march whatever the density beyond (the terms left sum to between 0 and T·far),
and much closer where the density behind the wall stays level, so the layout engine can stop
rays early (``LAYOUT_STOP_TRANSMITTANCE``; the depth errors and time it costs and saves are
measured in ``docs/performance.md``, "The layout engine on an AVX2-only CPU"). A ray spent in
the coarse pass gets the same tail, at its last coarse interval's optical depth per fine sample.

**Coarse pass** (``coarse`` = r > 1). Most of a secondary ray crosses free floor, where ρ is
small and smooth, before it meets the wall where its transmittance is spent. The coarse pass
marches every r-th sample (t = r·h·m) with the exact segment angles between them, so its
optical depth is the same integral with r times the step, and adds each coarse interval's r
terms T_k as the trapezoid between the transmittances at its ends. A ray leaves it at the
first coarse interval whose optical depth exceeds ``RISE_OPTICAL_DEPTH`` (where its
transmittance starts to fall by more than a few per cent); the fine pass then marches it from
the first sample of the interval before that one (a coarse sample can fall in a dip of the
density at the wall's edge, so the rise can show one interval late). Its cost follows the wall
distance / r plus a few fine samples at the wall, not the wall distance. What is given up:
density that rises and falls again between two coarse samples (an occluder thinner than r·h)
is integrated at the coarse samples only; ``coarse=1`` marches every sample finely (exact).
"""

from __future__ import annotations

from typing import NamedTuple

import cv2
import numpy as np
from numpy.typing import NDArray

from seg2reg.service.core.geometry import vector_math

FloatArray = NDArray[np.floating]

RISE_OPTICAL_DEPTH = 0.02
"""A ray leaves the coarse pass at the first coarse interval with more optical depth than this."""

_FIRST_FINE_CHUNK = 12
"""Samples of a ray's first fine chunk after the coarse pass (most rays end in it)."""

_COARSE_CHUNK = 16
"""Coarse samples per step of the coarse pass (rays leave it between steps)."""


class PlaneLookup:
    """Bilinear lookup of one half of a logit map; columns wrap circularly, rows clamp."""

    def __init__(self, logits: FloatArray, plane_z: float) -> None:
        height, width = logits.shape
        half = height // 2
        rows = logits[half:] if plane_z > 0 else logits[:half]
        # One wrapped column on each side: padded column j + 1 is image column j.
        self.table = np.ascontiguousarray(np.concatenate([rows[:, -1:], rows, rows[:, :1]], axis=1))
        self.row_offset = half if plane_z > 0 else 0
        self.col_scale = width / (2.0 * np.pi)
        self.col_offset = width / 2.0 - 0.5 + 1.0
        self.row_scale = height / np.pi
        self.row_shift = height / 2.0 - 0.5 - self.row_offset

    def __call__(self, u: FloatArray, v: FloatArray) -> FloatArray:
        """Interpolated logits at azimuths u and elevations v (same shape, radians)."""
        return self.sample_in_place(np.array(u), np.array(v))

    def sample_in_place(self, u: FloatArray, v: FloatArray) -> FloatArray:
        """Like calling the lookup, but overwrites ``u`` and ``v`` with pixel coordinates."""
        cols, rows = u, v
        cols *= self.col_scale
        cols += self.col_offset
        rows *= self.row_scale
        rows += self.row_shift
        if self.table.dtype == np.float32:
            return cv2.remap(self.table, cols, rows, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        return self._exact(rows, cols)

    def _exact(self, rows: FloatArray, cols: FloatArray) -> FloatArray:
        """Bilinear gather in NumPy (float64); overwrites ``rows`` and ``cols``."""
        n_rows, n_cols = self.table.shape
        np.clip(rows, 0.0, n_rows - 1.0, out=rows)
        index = np.minimum(rows.astype(np.intp), n_rows - 2)
        col0 = np.minimum(cols.astype(np.intp), n_cols - 2)
        rows -= index  # fractional parts
        cols -= col0
        index *= n_cols
        index += col0
        flat = self.table.ravel()
        top, top_right = flat.take(index), flat.take(index + 1)
        bottom, bottom_right = flat.take(index + n_cols), flat.take(index + n_cols + 1)
        top_right -= top
        top_right *= cols
        top += top_right
        bottom_right -= bottom
        bottom_right *= cols
        bottom += bottom_right
        bottom -= top
        bottom *= rows
        top += bottom
        return top


class MarchSettings(NamedTuple):
    """How ``march_block`` samples: K samples of step h (far / K) on the plane z = plane_z; rays
    leave below ``stop_transmittance``; ``chunk`` samples per step; coarse factor r ≥ 1."""

    n_samples: int
    step: float
    plane_z: float
    stop_transmittance: float
    chunk: int
    coarse: int


class _Rays:
    """Per-ray constants and state of rays o + t·d, as (1, A) rows of (6, A) and (A,) arrays.

    ``done`` counts the samples already accounted for (T_1…T_done summed into ``depth``), and
    ``transmittance`` is T_{done+1}.
    """

    def __init__(self, ray_o: NDArray[np.float64], ray_d: NDArray[np.float64], plane_z: float, dtype: np.dtype) -> None:
        along = np.einsum("ij,ij->i", ray_o, ray_d)  # the line's foot is at t = −o·d
        offset = np.sqrt(plane_z**2 + (ray_o[:, 0] * ray_d[:, 1] - ray_o[:, 1] * ray_d[:, 0]) ** 2)
        columns = (ray_o[:, 0], ray_o[:, 1], ray_d[:, 0], ray_d[:, 1], along, 1.0 / offset)
        self.constants = np.stack(columns).astype(dtype)  # (6, A)
        self.plane_z = dtype.type(plane_z)
        self.index = np.arange(len(ray_o))
        self.done = np.zeros(len(ray_o), dtype=np.int64)
        self.depth = np.zeros(len(ray_o), dtype=dtype)
        self.transmittance = np.ones(len(ray_o), dtype=dtype)

    def __len__(self) -> int:
        return len(self.index)

    def subset(self, keep: NDArray[np.bool_]) -> _Rays:
        """The rays where ``keep`` (A,) holds; taken by index, which cost 7–14 % less of the
        marching than five boolean masks (the same depths to the last bit or one ulp)."""
        rows = np.flatnonzero(keep)
        rays = object.__new__(_Rays)
        rays.constants, rays.plane_z = self.constants.take(rows, axis=1), self.plane_z
        for name in ("index", "done", "depth", "transmittance"):
            setattr(rays, name, getattr(self, name).take(rows))
        return rays

    def optical_depth(self, lookup: PlaneLookup, t: FloatArray, t_before: FloatArray) -> FloatArray:
        """(C, A) running sums Σ_{j≤k} ρ_j Δ_j over the samples t, (C, A) or (C, 1).

        ``t_before`` (1, A) or (1, 1): each ray's sample before the first (0 for none).
        """
        ox, oy, dx, dy, along, inv_offset = self.constants[:, None, :]
        x = dx * t
        x += ox
        y = dy * t
        y += oy
        if x.dtype == np.float32:
            azimuth = vector_math.azimuth(x, y)
            elevation = vector_math.elevation(cv2.magnitude(x, y, magnitude=x), float(self.plane_z))
        else:
            azimuth = np.arctan2(x, y)
            elevation = np.arctan2(self.plane_z, cv2.magnitude(x, y, magnitude=x), out=x)
        rho = vector_math.softplus_any_in_place(lookup.sample_in_place(azimuth, elevation))
        tangent = np.concatenate([np.broadcast_to(t_before, (1, t.shape[1])), t]) + along
        tangent *= inv_offset  # (C + 1, A) tan θ of the angles seen from the camera
        rho *= _angle_steps(tangent)
        rho *= lookup.row_scale  # Δ in pixels: H/π per radian
        return vector_math.prefix_sum_rows(rho)


def march_block(
    lookup: PlaneLookup,
    ray_o: NDArray[np.float64],
    ray_d: NDArray[np.float64],
    settings: MarchSettings,
    dtype: np.dtype,
) -> FloatArray:
    """Depths (R,) of R rays o + t·d (R, 2) each; see the module docstring."""
    rays = _Rays(ray_o, ray_d, settings.plane_z, dtype)
    depth = np.empty(len(ray_o), dtype=dtype)
    if settings.coarse > 1:
        rays = _coarse_pass(lookup, rays, settings, depth)
    _fine_pass(lookup, rays, settings, depth)
    return depth


def _coarse_pass(lookup: PlaneLookup, rays: _Rays, settings: MarchSettings, depth: FloatArray) -> _Rays:
    """March every r-th sample; returns the rays that met a rise or have fine samples left (``done``
    one coarse interval before the rising one: a coarse sample can fall in a dip of the density at
    the wall's edge), and writes the depths of the others into ``depth``.

    Consecutive chunks share one interval: a chunk commits all its intervals but the last, which
    the next chunk marches again, so the interval before a rise is never committed yet.
    """
    n_coarse, finished, first = settings.n_samples // settings.coarse, [], 0
    while len(rays) and first < n_coarse:
        count = min(_COARSE_CHUNK, n_coarse - first)
        last_chunk = first + count == n_coarse
        optical, intervals = _coarse_chunk(lookup, rays, settings, first, count)
        increments = np.diff(optical, axis=0, prepend=0.0)  # (C, A) each interval's optical depth
        later = vector_math.rows_from_first_true(increments > RISE_OPTICAL_DEPTH)  # from the first rise on
        rose = later > 0
        kept = np.where(rose, np.maximum(count - later - 1, 0), count if last_chunk else count - 1)
        _commit(rays, optical, intervals, kept, settings.coarse)
        spent_mask = ~rose & (rays.transmittance < settings.stop_transmittance)
        spent = np.flatnonzero(spent_mask)
        if len(spent):  # a spent ray committed ≥ 1 interval: its last one's depth per fine sample
            per_sample = increments[kept[spent] - 1, spent] / settings.coarse
            rays.depth[spent] += _tail(rays.transmittance[spent], rays.done[spent], per_sample, settings)
            rays.done[spent] = settings.n_samples
        leave = rose | spent_mask
        if leave.any():
            finished.append(rays.subset(leave))
            rays = rays.subset(~leave)
        first += count if last_chunk else count - 1
    return _concatenate([*finished, rays], depth, settings.n_samples)


def _coarse_chunk(
    lookup: PlaneLookup, rays: _Rays, settings: MarchSettings, first: int, count: int
) -> tuple[FloatArray, FloatArray]:
    """(C, A) optical depths at coarse samples first + 1 … first + C (from the chunk's start), and
    (C, A) prefix sums of h·Σ T_k over each interval's r fine samples (trapezoid between its ends,
    relative to the transmittance at the chunk's start)."""
    r, dtype = settings.coarse, rays.depth.dtype
    coarse_step = dtype.type(r * settings.step)
    t = (coarse_step * np.arange(first + 1, first + count + 1, dtype=dtype))[:, None]
    optical = rays.optical_depth(lookup, t, np.full((1, 1), coarse_step * first, dtype=dtype))
    after = np.exp(-optical)
    intervals = after * dtype.type(settings.step * (r - 1) / 2)
    intervals[0] += dtype.type(settings.step * (r + 1) / 2)
    intervals[1:] += after[:-1] * dtype.type(settings.step * (r + 1) / 2)
    return optical, vector_math.prefix_sum_rows(intervals)


def _commit(rays: _Rays, optical: FloatArray, intervals: FloatArray, kept: NDArray[np.int64], coarse: int) -> None:
    """Add each ray's first ``kept`` coarse intervals of the chunk to its depth and transmittance."""
    reached = np.flatnonzero(kept > 0)
    lead = kept[reached] - 1
    rays.depth[reached] += rays.transmittance[reached] * intervals[lead, reached]
    rays.transmittance[reached] *= np.exp(-optical[lead, reached])
    rays.done += coarse * kept


def _concatenate(parts: list[_Rays], depth: FloatArray, n_samples: int) -> _Rays:
    """The rays of ``parts`` with samples left; the depths of the others go into ``depth``."""
    rays = parts[0]
    for part in parts[1:]:
        joined = object.__new__(_Rays)
        joined.constants = np.concatenate([rays.constants, part.constants], axis=1)
        joined.plane_z = rays.plane_z
        for name in ("index", "done", "depth", "transmittance"):
            setattr(joined, name, np.concatenate([getattr(rays, name), getattr(part, name)]))
        rays = joined
    complete = rays.done >= n_samples
    depth[rays.index[complete]] = rays.depth[complete]
    return rays.subset(~complete)


def _fine_pass(lookup: PlaneLookup, rays: _Rays, settings: MarchSettings, depth: FloatArray) -> None:
    """March every sample from each ray's ``done`` on; writes the depths into ``depth``."""
    dtype, step = rays.depth.dtype, rays.depth.dtype.type(settings.step)
    chunk = min(_FIRST_FINE_CHUNK, settings.chunk) if settings.coarse > 1 else settings.chunk
    while len(rays):
        offsets = np.arange(1, chunk + 1, dtype=np.int64)[:, None]
        index = rays.done + offsets  # (C, A) sample numbers k
        t = index.astype(dtype) * step
        optical = rays.optical_depth(lookup, t, (rays.done * step).astype(dtype)[None])
        decay = np.exp(-optical)  # (C, A): T_{k+1} / T_{done+1}
        decay[index + 1 > settings.n_samples] = 0.0  # terms T_{k+1} beyond T_K are not counted
        rays.depth += step * rays.transmittance * (1.0 + decay[:-1].sum(axis=0))
        rays.transmittance *= decay[-1]
        rays.done += chunk
        spent = rays.transmittance < settings.stop_transmittance
        if spent.any():
            last = optical[-1, spent] - (optical[-2, spent] if chunk > 1 else 0.0)  # the last sample's
            rays.depth[spent] += _tail(rays.transmittance[spent], rays.done[spent], last, settings)
        ended = spent | (rays.done >= settings.n_samples)
        depth[rays.index[ended]] = rays.depth[ended]
        rays = rays.subset(~ended)
        chunk = settings.chunk


def _tail(transmittance: FloatArray, done: NDArray[np.int64], last: FloatArray, settings: MarchSettings) -> FloatArray:
    """(S,) the depth terms h·Σ T_k beyond the ``done`` marched samples of S spent rays of
    transmittance T, extrapolated at ``last``, the optical depth of one fine sample where each
    stopped: h·T / (1 − e^−τ), at most T times the distance left."""
    last = np.maximum(last, 0.0)  # a difference of running sums: rounding can make it < 0
    step, left = transmittance.dtype.type(settings.step), (settings.n_samples - done).clip(0) * settings.step
    with np.errstate(divide="ignore"):
        series = step / -np.expm1(-last)  # h / (1 − e^−τ); inf where τ = 0
    return transmittance * np.minimum(series, left.astype(transmittance.dtype))


def _angle_steps(tangent: FloatArray) -> FloatArray:
    """(C, A) differences along axis 0 of arctan(tangent); ``tangent`` may be overwritten."""
    steps = vector_math.angle_steps(tangent) if tangent.dtype == np.float32 else None
    if steps is None:
        theta = np.arctan(tangent, out=tangent)
        steps = theta[1:] - theta[:-1]
    return steps
