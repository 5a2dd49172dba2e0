"""Render the simulated loft: a textured floor and shaded, marked pigeons, per camera.

Every bird part (:mod:`.body`) is an ellipsoid ray-cast exactly through each
pixel of its image-space bounding box (rays through pixel centres, with the
camera's lens distortion undone), with a z-buffer, so occlusion is real and
agrees with :mod:`.visibility`. Parts carry markings a 2D pose model can learn
keypoints from: dark beak, white cere (nose), orange-ringed black eyes,
iridescent neck, pale keel patch on the breast, two dark wing bars near the
shoulders, a dark tail band, red legs; each bird has its own plumage shade.
Birds cast soft shadows on the floor.

>>> renderer = Renderer(seq.rig, len(seq.ids), seed=0)
>>> image = renderer.render(seq, t=0, cam=0)                 # (H, W, 3) uint8 BGR
>>> image, bird, depth = renderer.render(seq, 0, 0, buffers=True)

``bird`` is ``(H, W)`` int16: index (into ``seq.ids``) of the bird drawn at
each pixel, -1 for the floor; ``depth`` is the camera-frame z in metres (inf
for the floor).
"""

from __future__ import annotations

import cv2
import numpy as np

from muppet3d_ros.core.camera import Camera, Rig
from muppet3d_ros.sim.body import KEYPOINT_DIR, PART, BirdParts
from muppet3d_ros.sim.rig import ARENA_HALF
from muppet3d_ros.sim.sequence import SimSequence

#: Direction towards the light (world frame), a skylight slightly off zenith.
LIGHT = np.array([0.3, 0.2, 1.0]) / np.linalg.norm([0.3, 0.2, 1.0])
_AMBIENT = 0.45
_TEXTURE_M_PER_PX = 0.005
_TEXTURE_HALF = np.array([2.6, 2.2])

# Plumage bases (BGR): blue bar, dark checker, pale, red-brown.
_PALETTE = np.array([[160, 150, 142], [110, 104, 100], [190, 186, 182], [110, 125, 160]], float)
_EYE_L, _EYE_R = KEYPOINT_DIR[2], KEYPOINT_DIR[3]
_CERE = KEYPOINT_DIR[1]
_RING = np.linspace(0, 2 * np.pi, 16, endpoint=False)
_SIGNS = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], float)


def _floor_texture(seed: int) -> np.ndarray:
    """World-anchored floor texture (BGR float), :data:`_TEXTURE_M_PER_PX` per pixel."""
    rng = np.random.default_rng(np.random.SeedSequence([seed, 0xF100]))
    h, w = (2 * _TEXTURE_HALF[::-1] / _TEXTURE_M_PER_PX).astype(int)
    fine = cv2.GaussianBlur(rng.normal(0, 1, (h, w)), (0, 0), 2.5)
    # Blotches ~25 cm across: blur at 1/16 resolution, then upsample (cheap).
    low = cv2.GaussianBlur(rng.normal(0, 1, (h // 16 + 1, w // 16 + 1)), (0, 0), 25.0 / 16)
    coarse = cv2.resize(low, (w, h), interpolation=cv2.INTER_CUBIC)
    coarse /= coarse.std()
    shade = 1 + 0.05 * coarse
    ys, xs = np.mgrid[0:h, 0:w]
    wx = (xs + 0.5) * _TEXTURE_M_PER_PX - _TEXTURE_HALF[0]
    wy = _TEXTURE_HALF[1] - (ys + 0.5) * _TEXTURE_M_PER_PX
    arena = (np.abs(wx) <= ARENA_HALF[0]) & (np.abs(wy) <= ARENA_HALF[1])
    sawdust = np.array([150.0, 178.0, 196.0])
    concrete = np.array([118.0, 120.0, 122.0])
    # Fine grain only on the sawdust: it gives texture where the birds are and
    # keeps the JPEG frames small.
    shade = shade + np.where(arena, 0.03 * fine / fine.std(), 0.0)
    tex = np.where(arena[..., None], sawdust, concrete) * shade[..., None]
    edge = arena & ((np.abs(wx) > ARENA_HALF[0] - 0.02) | (np.abs(wy) > ARENA_HALF[1] - 0.02))
    tex[edge] = [70, 80, 90]
    return np.clip(tex, 0, 255).astype(np.float32)


class _CameraView:
    """Per-camera precomputation: pixel rays, floor points, background."""

    def __init__(self, camera: Camera, texture: np.ndarray) -> None:
        self.camera = camera
        H, W = camera.height, camera.width
        ys, xs = np.mgrid[0:H, 0:W].astype(np.float64) + 0.5
        rays = camera.undistort(np.stack([xs, ys], axis=-1))
        self.rx, self.ry = rays[..., 0], rays[..., 1]
        d_world = np.stack([self.rx, self.ry, np.ones_like(self.rx)], -1) @ camera.R
        origin = camera.center
        with np.errstate(divide="ignore", invalid="ignore"):
            s = -origin[2] / d_world[..., 2]
        hits_floor = s > 0
        floor = origin[:2] + s[..., None] * d_world[..., :2]
        floor[~hits_floor] = np.nan
        self.floor_xy = floor
        u = (floor[..., 0] + _TEXTURE_HALF[0]) / _TEXTURE_M_PER_PX - 0.5
        v = (_TEXTURE_HALF[1] - floor[..., 1]) / _TEXTURE_M_PER_PX - 0.5
        wall = np.array([132.0, 128.0, 125.0], np.float32)
        bg = cv2.remap(
            texture,
            np.nan_to_num(u, nan=-1e4).astype(np.float32),
            np.nan_to_num(v, nan=-1e4).astype(np.float32),
            cv2.INTER_LINEAR,
            borderMode=cv2.BORDER_CONSTANT,
            borderValue=wall.tolist(),
        )
        # Far floor and walls fade towards the wall colour.
        far = np.clip((np.abs(np.nan_to_num(floor, nan=9.0)) - _TEXTURE_HALF + 0.4).max(-1), 0, 1)
        self.background = bg * (1 - far[..., None]) + wall * far[..., None]
        self.light_cam = camera.R @ LIGHT


def _texture(part: int, u: np.ndarray, base: np.ndarray) -> np.ndarray:
    """Colour (BGR float, ``(N, 3)``) of a part at unit-sphere surface coordinates ``u``."""
    x, y, z = u[:, 0], u[:, 1], u[:, 2]
    col = np.broadcast_to(base, u.shape).copy()
    if part == PART["body"]:
        side = (np.abs(y) > 0.5) & (z > -0.35)
        bar = side & (((x > -0.52) & (x < -0.38)) | ((x > -0.22) & (x < -0.08)))
        col[bar] = base * 0.3
        col[(x > 0.55) & (z < 0.4) & (np.abs(y) < 0.65)] = [214, 218, 224]
        col[z > 0.75] *= 1.1
        col[z < -0.6] *= 0.8
    elif part == PART["neck"]:
        w = ((y + 1) / 2)[:, None]
        col = (1 - w) * np.array([90.0, 150.0, 70.0]) + w * np.array([150.0, 70.0, 130.0])
    elif part == PART["head"]:
        col *= 0.85
        for eye in (_EYE_L, _EYE_R):
            c = u @ eye
            col[c > 0.94] = [20, 110, 235]
            col[c > 0.975] = [15, 15, 15]
        col[u @ _CERE > 0.93] = [238, 238, 238]
    elif part == PART["beak"]:
        col[:] = [45, 42, 48]
    elif part == PART["tail"]:
        col *= 0.9
        col[x < -0.62] = [52, 50, 55]
    else:  # legs
        col[:] = [95, 95, 200]
    return col


class Renderer:
    """Draws frames of a :class:`~muppet3d_ros.sim.sequence.SimSequence` (or any bird parts)."""

    def __init__(self, rig: Rig, n_animals: int, seed: int = 0) -> None:
        texture = _floor_texture(seed)
        self.views = [_CameraView(cam, texture) for cam in rig]
        rng = np.random.default_rng(np.random.SeedSequence([seed, 0xC010]))
        base = _PALETTE[rng.integers(0, len(_PALETTE), n_animals)]
        self.colors = np.clip(base * rng.uniform(0.9, 1.1, (n_animals, 1)), 0, 255)

    def render(
        self, seq: SimSequence, t: int, cam: int, buffers: bool = False
    ) -> np.ndarray | tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Image of frame ``t`` in camera ``cam`` at its shutter instant (optionally with
        bird-index and depth buffers)."""
        view = seq.view_parts[cam]
        parts = BirdParts(view.centers[t], view.rotations[t], view.axes[t])
        return self.render_parts(cam, parts, seq.present[t], buffers)

    def render_parts(
        self, cam: int, parts: BirdParts, present: np.ndarray, buffers: bool = False
    ) -> np.ndarray | tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Image of birds given as parts with leading shape ``(A,)``, only those ``present``."""
        view = self.views[cam]
        H, W = view.background.shape[:2]
        image = view.background.copy()
        depth = np.full((H, W), np.inf)
        bird = np.full((H, W), -1, dtype=np.int16)
        animals = np.flatnonzero(present)
        for a in animals:
            self._shadow(view, image, parts, a)
        for a in animals:
            self._bird(view, image, depth, bird, parts, a)
        out = np.clip(image, 0, 255).astype(np.uint8)
        return (out, bird, depth) if buffers else out

    @staticmethod
    def _bbox(view: _CameraView, corners: np.ndarray) -> tuple[slice, slice] | None:
        """Pixel window covering projected world ``corners``, or None if off-image."""
        cam = view.camera
        px = cam.project(corners)
        if not np.isfinite(px).all():
            return None
        x0, y0 = np.floor(px.min(0)).astype(int) - 2
        x1, y1 = np.ceil(px.max(0)).astype(int) + 2
        x0, y0, x1, y1 = max(x0, 0), max(y0, 0), min(x1, cam.width), min(y1, cam.height)
        if x0 >= x1 or y0 >= y1:
            return None
        return slice(y0, y1), slice(x0, x1)

    def _shadow(self, view: _CameraView, image: np.ndarray, parts: BirdParts, a: int) -> None:
        """Darken the floor under bird ``a``: two nested ellipses for a soft edge."""
        body = PART["body"]
        c = parts.centers[a, body]
        fwd = parts.rotations[a, body][:2, 0]
        fwd = fwd / np.linalg.norm(fwd)
        side = np.array([-fwd[1], fwd[0]])
        r = parts.axes[a, body, :2] * [1.3, 1.2]
        ring = c[:2] + np.outer(np.cos(_RING) * r[0], fwd) + np.outer(np.sin(_RING) * r[1], side)
        px = view.camera.project(np.column_stack([ring, np.zeros(len(ring))]))
        if not np.isfinite(px).all():
            return
        win = self._bbox(view, np.column_stack([ring, np.zeros(len(ring))]))
        if win is None:
            return
        origin = np.array([win[1].start, win[0].start])
        mask = np.zeros((win[0].stop - win[0].start, win[1].stop - win[1].start), np.uint8)
        centre_px = px.mean(0)
        for scale in (1.0, 0.65):
            poly = centre_px + scale * (px - centre_px) - origin
            cv2.fillPoly(mask, [np.round(poly * 16).astype(np.int32)], 1, cv2.LINE_AA, 4)
            image[win][mask > 0] *= np.float32(0.85)
            mask[:] = 0

    def _bird(
        self,
        view: _CameraView,
        image: np.ndarray,
        depth: np.ndarray,
        bird: np.ndarray,
        parts: BirdParts,
        a: int,
    ) -> None:
        """Ray-cast all parts of bird ``a`` over its window at once; z-test; shade the winners."""
        cam = view.camera
        c, R, ax = parts.centers[a], parts.rotations[a], parts.axes[a]  # (P, 3), (P, 3, 3), (P, 3)
        corners = c[:, None, :] + np.einsum("pij,pkj->pki", R, _SIGNS[None] * ax[:, None, :])
        px = cam.project(corners)  # (P, 8, 2)
        if not np.isfinite(px).all():
            return
        lo = np.maximum(np.floor(px.min(1)).astype(int) - 2, 0)
        hi = np.minimum(np.ceil(px.max(1)).astype(int) + 2, [cam.width, cam.height])
        x0, y0 = lo.min(0)
        x1, y1 = hi.max(0)
        if x0 >= x1 or y0 >= y1:
            return
        win = slice(y0, y1), slice(x0, x1)
        Rc = cam.R @ R  # part -> camera
        cc = c @ cam.R.T + cam.t
        M = (Rc / ax[:, None, :] ** 2) @ np.swapaxes(Rc, 1, 2)
        Mc = np.einsum("pij,pj->pi", M, cc)
        qc = np.einsum("pi,pi->p", cc, Mc) - 1.0
        s = np.full((len(c), y1 - y0, x1 - x0), np.inf)
        for p in range(len(c)):
            if lo[p, 0] >= hi[p, 0] or lo[p, 1] >= hi[p, 1]:
                continue
            sub = slice(lo[p, 1], hi[p, 1]), slice(lo[p, 0], hi[p, 0])
            x, y = view.rx[sub], view.ry[sub]
            m = M[p]
            qa = (
                m[0, 0] * x * x
                + m[1, 1] * y * y
                + m[2, 2]
                + 2 * (m[0, 1] * x * y + m[0, 2] * x + m[1, 2] * y)
            )
            qb = Mc[p, 0] * x + Mc[p, 1] * y + Mc[p, 2]
            disc = qb * qb - qa * qc[p]
            hit = disc > 0
            depth_p = (qb - np.sqrt(np.where(hit, disc, 0.0))) / qa
            s[p, sub[0].start - y0 : sub[0].stop - y0, sub[1].start - x0 : sub[1].stop - x0] = (
                np.where(hit & (depth_p > 0), depth_p, np.inf)
            )
        x, y = view.rx[win][None], view.ry[win][None]
        part = np.argmin(s, axis=0)
        sd = np.take_along_axis(s, part[None], 0)[0]
        zwin = depth[win]
        draw = sd < zwin
        if not draw.any():
            return
        part, sd = part[draw], sd[draw]
        pts = np.stack([x[0][draw] * sd, y[0][draw] * sd, sd], axis=-1) - cc[part]
        u = np.einsum("nji,nj->ni", Rc[part], pts) / ax[part]  # unit-sphere surface coordinates
        normal = np.einsum("nij,nj->ni", Rc[part], u / ax[part])
        normal /= np.linalg.norm(normal, axis=-1, keepdims=True)
        shade = _AMBIENT + (1 - _AMBIENT) * np.clip(normal @ view.light_cam, 0, 1)
        color = np.empty_like(u)
        for p in np.unique(part):
            sel = part == p
            color[sel] = _texture(int(p), u[sel], self.colors[a])
        zwin[draw] = sd
        image[win][draw] = color * shade[:, None]
        bird[win][draw] = a
