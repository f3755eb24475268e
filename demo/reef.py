"""The reef scene of `make_frames.py --scene reef`: one seabed in world coordinates (metres
along the track from its start, metres across it, port side positive) that every frame and
every camera looks at through its own window, so that consecutive frames overlap and the
port and starboard cameras see two strips of the same reef.

The seabed along the track (metres from its start; frame i starts 0.5 i m along it and
covers 1.5 m):

- 0 to 4 m: open reef pavement, rubble and bare rock crusted with pink crustose coralline
  algae and tufts of turf, no live coral (a head of coral off the starboard side): where a
  device should go;
- 4 to 4.6 m: a sand channel;
- 4.6 to 9.6 m: a coral-rich stretch, massive (Porites-like) and knobby branching
  (Pocillopora-like) colonies side by side: no device;
- 9.6 to 10.3 m: a sand channel;
- 10.3 to 14 m: open pavement again (a head of coral off the port side);
- beyond 14 m: a sand flat.

The committed patch model reads the pavement as deploy, the colonies as coral and the sand
as no_deploy; open water, which it never learnt, it reads as coral, so the scene has none.

Every texture is value noise whose lattice values are hashed from world coordinates, so a
spot of seabed looks the same in every frame that sees it. Nothing here is copied from real
photos: the colours and roughness were chosen so that the models trained on the Moorea
quadrats (models/) read each kind of seabed as that kind.
"""

import math

import numpy as np
from PIL import Image

# Seabed the frame covers along the track (the profiles' `vessel.footprint_along_track_m`).
FOOTPRINT_ALONG_M = 1.5
# The reference frame width the texture scales are tuned at.
REFERENCE_WIDTH = 1792
# Where each camera looks across the track (m, port positive).
CAMERA_OFFSET_M = {"down": 0.0, "port": 1.1, "starboard": -1.1}

# Coral stretches: (along from m, along to m, across from m, across to m, colonies per m^2);
# the density ramps up over CORAL_EDGE_M inside each edge.
CORAL_PATCHES = [
    (4.6, 9.6, -3.0, 3.0, 60.0),  # the coral-rich stretch that every camera crosses
    (11.0, 13.6, 0.8, 2.2, 60.0),  # coral off the port side
    (0.6, 3.2, -2.2, -0.8, 60.0),  # and off the starboard side at the start
]
CORAL_EDGE_M = 0.3
BACKGROUND_COLONIES_PER_M2 = 0.4
# Sand: (along from m, along to m) stretches: channels on either side of the coral-rich
# stretch, and the sand flat beyond the reef.
SAND_STRETCHES = [(4.0, 4.6), (9.6, 10.3), (14.0, 1e9)]
SAND_EDGE_M = 0.3

PAVEMENT_MEAN = np.array([140.0, 150.0, 135.0])
CCA_PINK = np.array([176.0, 136.0, 166.0])
TURF = np.array([112.0, 124.0, 84.0])
SAND = np.array([185.0, 200.0, 190.0])
CORAL_COLOURS = {
    "massive": [np.array([204.0, 192.0, 142.0]), np.array([186.0, 176.0, 128.0])],
    "branching": [np.array([164.0, 146.0, 112.0]), np.array([150.0, 150.0, 118.0])],
}

_M64 = np.uint64(0xFFFFFFFFFFFFFFFF)


def _hash(ix, iy, salt):
    """A value in [0, 1) for each lattice point (ix, iy): splitmix64 of the point and salt."""
    with np.errstate(over="ignore"):
        z = (ix.astype(np.uint64) * np.uint64(0x9E3779B97F4A7C15)) ^ (
            iy.astype(np.uint64) * np.uint64(0xC2B2AE3D27D4EB4F)
        )
        z = z ^ np.uint64(salt & 0xFFFFFFFFFFFFFFFF)
        z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
        z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
        z = z ^ (z >> np.uint64(31))
    return ((z >> np.uint64(40)).astype(np.float32)) / np.float32(1 << 24)


class Window:
    """The seabed a frame sees: `w` x `h` pixels, its top-left pixel at world pixel
    (`x0`, `y0`) (x along the track, y across it, starboard-ward)."""

    def __init__(self, along_m, across_m, w, h):
        self.w, self.h = w, h
        self.px_per_m = w / FOOTPRINT_ALONG_M
        self.scale = w / REFERENCE_WIDTH
        self.x0 = along_m * self.px_per_m
        self.y0 = -across_m * self.px_per_m - h / 2

    def noise(self, cell_px, salt):
        """Value noise of lattice spacing `cell_px` reference pixels, bilinear between
        lattice points, in [0, 1)."""
        c = cell_px * self.scale
        if c <= 1.0:  # one lattice point per pixel
            xs = np.floor(self.x0 + np.arange(self.w)).astype(np.int64)
            ys = np.floor(self.y0 + np.arange(self.h)).astype(np.int64)
            return _hash(xs[None, :], ys[:, None], salt)
        gx0 = math.floor(self.x0 / c) - 2
        gy0 = math.floor(self.y0 / c) - 2
        nx = int(math.ceil(self.w / c)) + 5
        ny = int(math.ceil(self.h / c)) + 5
        grid = _hash(np.arange(gx0, gx0 + nx)[None, :], np.arange(gy0, gy0 + ny)[:, None], salt)
        box = (
            self.x0 / c - gx0 + 0.5,
            self.y0 / c - gy0 + 0.5,
            self.x0 / c - gx0 + 0.5 + self.w / c,
            self.y0 / c - gy0 + 0.5 + self.h / c,
        )
        img = Image.fromarray(grid, mode="F").resize((self.w, self.h), Image.BILINEAR, box=box)
        return np.asarray(img, dtype=np.float32)

    def fbm(self, salt, cells, gain):
        """Octaves of [`noise`] from the coarsest cell down, each `gain` times the last;
        zero mean, unit standard deviation over a large area."""
        acc = np.zeros((self.h, self.w), np.float32)
        amp, var = 1.0, 0.0
        for k, cell in enumerate(cells):
            if cell * self.scale < 0.5:
                break
            acc += amp * (self.noise(cell, salt * 64 + k) - 0.5)
            var += amp * amp / 12.0
            amp *= gain
        return acc / math.sqrt(var)

    def along_m(self):
        """Along-track position (m) of each pixel column."""
        return (self.x0 + np.arange(self.w) + 0.5) / self.px_per_m

    def across_m(self):
        """Across-track position (m, port positive) of each pixel row."""
        return -(self.y0 + np.arange(self.h) + 0.5) / self.px_per_m


FINE = (512, 256, 128, 64, 32, 16, 8, 4, 2, 1)
COARSE = (512, 256, 128, 64, 32)


def pavement(win, seed):
    """Reef pavement and rubble: rough grey rock, pink coralline crusts, turf tufts."""
    rough = win.fbm(seed + 1, FINE, 0.9)
    cca = np.clip(win.fbm(seed + 2, COARSE, 0.55) * 0.9 + 0.1, 0, 1)[..., None]
    turf = np.clip(win.fbm(seed + 3, COARSE, 0.55) * 0.9 - 0.3, 0, 1)[..., None]
    tint = [win.fbm(seed + 4 + i, FINE[:8], 0.6) for i in range(3)]
    base = PAVEMENT_MEAN * (1 - 0.3 * cca - 0.35 * turf) + CCA_PINK * 0.3 * cca + TURF * 0.35 * turf
    img = base + 45.0 * rough[..., None] + 9.0 * np.stack(tint, axis=-1)
    return img


def sand(win, seed):
    """Pale coral sand: fine grain, low contrast, dark grains of rubble and shell."""
    grain = win.fbm(seed + 11, (256, 64, 16, 4, 2), 0.5)
    specks = (win.noise(1, seed * 64 + 12) < 0.05).astype(np.float32)
    specks = np.maximum(specks, 0.5 * (win.noise(2, seed * 64 + 13) < 0.05))
    return SAND + (10.0 * grain - 70.0 * specks)[..., None]


def coral_density(along, across):
    """Coral colonies per square metre at a point of the seabed."""

    def ramp(lo, hi, v):
        return np.clip(np.minimum(v - lo, hi - v) / CORAL_EDGE_M, 0.0, 1.0)

    d = BACKGROUND_COLONIES_PER_M2
    for s0, s1, y0, y1, peak in CORAL_PATCHES:
        d += peak * ramp(s0, s1, along) * ramp(y0, y1, across)
    return d


def sand_level(along):
    """How far into a sand stretch a point along the track is: 0 outside, 1 inside."""
    level = 0.0
    for s0, s1 in SAND_STRETCHES:
        level = max(level, min(1.0, (along - s0) / SAND_EDGE_M + 0.5, (s1 - along) / SAND_EDGE_M + 0.5))
    return max(0.0, level)


CELL_M = 0.15  # colonies are placed on a world lattice of this spacing, at most one per cell


def colonies(seed, along_lo, along_hi, across_lo, across_hi):
    """The colonies whose cells lie in the area (with a margin for their size): each as
    (kind, colour, [(along m, across m, radius m), ...] its lobes or knobs)."""
    out = []
    margin = 0.35
    for ix in range(math.floor((along_lo - margin) / CELL_M), math.ceil((along_hi + margin) / CELL_M)):
        for iy in range(math.floor((across_lo - margin) / CELL_M), math.ceil((across_hi + margin) / CELL_M)):
            rng = np.random.default_rng([seed, ix + (1 << 20), iy + (1 << 20)])
            cx, cy = (ix + rng.random()) * CELL_M, (iy + rng.random()) * CELL_M
            p = 1 - math.exp(-float(coral_density(cx, cy)) * CELL_M * CELL_M)
            if sand_level(cx) > 0.5 or rng.random() >= p:
                continue
            massive = rng.random() < 0.5
            r = rng.uniform(0.06, 0.16) if massive else rng.uniform(0.05, 0.12)
            colour = CORAL_COLOURS["massive" if massive else "branching"][rng.integers(0, 2)]
            colour = colour * rng.uniform(0.92, 1.06)
            parts = []
            if massive:  # a few big, smooth lobes
                for _ in range(int(rng.integers(4, 8))):
                    a, d = rng.uniform(0, 2 * math.pi), r * rng.uniform(0, 0.55)
                    parts.append((cx + d * math.cos(a), cy + d * math.sin(a), r * rng.uniform(0.35, 0.6)))
            else:  # many small knobs packed in a round head
                for _ in range(int(rng.integers(35, 60))):
                    a, d = rng.uniform(0, 2 * math.pi), r * math.sqrt(rng.random())
                    parts.append((cx + d * math.cos(a), cy + d * math.sin(a), r * rng.uniform(0.12, 0.2)))
            out.append(("massive" if massive else "branching", colour, parts))
    return out


def draw_colonies(img, win, seed):
    """Paints the colonies over the substrate: a domed height field per colony, lit from
    the top left, with the colony's shadow on the seabed beside it."""
    ppm = win.px_per_m
    along0 = win.x0 / ppm
    across_top = -win.y0 / ppm
    texture = win.fbm(seed + 21, (16, 8, 4, 2), 0.6)
    for kind, colour, parts in colonies(
        seed, along0, along0 + win.w / ppm, across_top - win.h / ppm, across_top
    ):
        px = [((a - along0) * ppm, (across_top - c) * ppm, r * ppm) for a, c, r in parts]
        x_lo = max(0, int(min(p[0] - p[2] for p in px)) - 4)
        x_hi = min(win.w, int(max(p[0] + p[2] for p in px)) + 12)
        y_lo = max(0, int(min(p[1] - p[2] for p in px)) - 4)
        y_hi = min(win.h, int(max(p[1] + p[2] for p in px)) + 12)
        if x_hi - x_lo < 2 or y_hi - y_lo < 2:
            continue
        yy, xx = np.mgrid[y_lo:y_hi, x_lo:x_hi].astype(np.float32)
        height = np.zeros(yy.shape, np.float32)
        shadow = np.zeros(yy.shape, np.float32)
        off = 0.25 * max(p[2] for p in px)
        for x, y, r in px:
            d2 = ((xx - x) ** 2 + (yy - y) ** 2) / (r * r)
            height = np.maximum(height, r * np.sqrt(np.clip(1 - d2, 0, 1)))
            s2 = ((xx - x - off) ** 2 + (yy - y - off) ** 2) / (r * r)
            shadow = np.maximum(shadow, np.clip(1.2 - s2, 0, 1))
        region = img[y_lo:y_hi, x_lo:x_hi]
        region *= (1 - 0.45 * shadow)[..., None]
        gy, gx = np.gradient(height)
        light = np.clip(0.8 - 0.55 * (gx + gy) / math.sqrt(2), 0.35, 1.25)
        rim = np.clip(height / (0.15 * max(p[2] for p in px)), 0, 1)
        tex = texture[y_lo:y_hi, x_lo:x_hi]
        if kind == "branching":  # pale tips on the knobs
            light = light * (0.85 + 0.3 * np.clip(height / max(p[2] for p in px), 0, 1))
        surface = colour * (light + 0.03 * tex)[..., None]
        inside = (height > 0)[..., None]
        region[:] = np.where(inside, region * (1 - rim[..., None]) + surface * rim[..., None], region)


def frame(seed, camera, index, metres_per_frame, w, h):
    """Frame `index` of camera `camera`: the seabed from `index * metres_per_frame` along the
    track, `w` x `h` pixels, as a PIL image."""
    win = Window(index * metres_per_frame, CAMERA_OFFSET_M[camera], w, h)
    along = win.along_m()[None, :]
    across = win.across_m()[:, None]
    img = pavement(win, seed)
    # sand: the stretches, their edges frayed into the rubble, and the pockets of sand
    # between the colonies where the coral is dense
    level = np.array([sand_level(a) for a in along[0]], np.float32)[None, :]
    pockets = np.clip((coral_density(along, across) - 10.0) / 30.0, 0, 1)
    patches = win.fbm(seed + 31, (512, 256, 128), 0.5)
    sand_share = np.clip(np.maximum(level, pockets) * 1.6 + 0.35 * patches - 0.3, 0, 1)[..., None]
    if sand_share.max() > 0:
        img = img * (1 - sand_share) + sand(win, seed) * sand_share
    draw_colonies(img, win, seed)
    return Image.fromarray(np.clip(img, 0, 255).astype(np.uint8))
