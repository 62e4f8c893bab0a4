"""How the simulated scene looks, per task seed: fabric colour and print, table finish, lighting.

A cloth that is always the same blue on a plain grey table under the same light never stresses
segmentation (it matched MuJoCo's own segmentation with IoU 1.000), so each seed draws:

- a fabric colour (`FABRIC_COLOURS`, all saturated: the automatic segmentation is Otsu on
  saturation) and a print (`PRINTS`: plain, gingham, stripes, dots — luminance patterns over the
  plain weave, within the colour, so a print is texture for the Gabor bank and never a hole in
  the mask), with a mild sheen (specular 0.05–0.25);
- a table finish (`TABLES`: laminate grain, felt mottle, speckled linoleum) in a low-saturation
  tint (`TABLE_TINTS`, saturation ≤ 0.13 against the fabrics' ≥ 0.75);
- the sun's direction and brightness and the ambient light (like a lab across a day).

Every print and finish is its own texture and material in the MJCF, painted once when the world is
built (before any renderer uploads textures); a seed only picks material ids and colours, which
MuJoCo reads at every scene update, so the camera's GL context never re-uploads anything. All of
it is deterministic in the seed: the same task renders the same image.
"""

from __future__ import annotations

import mujoco
import numpy as np

FABRIC_TEXELS = 512  # over the 0.4 m cloth: 0.8 mm per texel, a thread every 2 texels
TABLE_TEXELS = 512  # repeated twice a metre: 1 mm per texel, about a pixel of the top camera
PRINTS = ("plain", "gingham", "stripes", "dots")
TABLES = ("laminate", "felt", "linoleum")
FABRIC_COLOURS = (  # rgba multiplies the texture: (blue, red, green, mustard, purple, teal, orange)
    (0.12, 0.32, 0.85),
    (0.78, 0.13, 0.12),
    (0.14, 0.52, 0.22),
    (0.85, 0.62, 0.10),
    (0.45, 0.20, 0.66),
    (0.05, 0.52, 0.56),
    (0.90, 0.42, 0.08),
)
TABLE_TINTS = ((0.47, 0.47, 0.46), (0.56, 0.53, 0.49), (0.32, 0.32, 0.33), (0.45, 0.47, 0.50))
PRINT_DEPTH = 0.22  # how much darker a print's dark tone is than its light one


def _smooth_noise(rng: np.random.Generator, texels: int, cell: int) -> np.ndarray:
    """Noise with features about `cell` texels wide, in [-1, 1], tiling seamlessly."""
    coarse = rng.normal(0, 1, (texels // cell, texels // cell))
    blocky = np.kron(coarse, np.ones((cell, cell)))
    window = np.outer(*[np.hanning(cell + 1)] * 2)
    smooth = np.real(np.fft.ifft2(np.fft.fft2(blocky) * np.fft.fft2(window, blocky.shape)))
    return smooth / (np.abs(smooth).max() + 1e-12)


def weave(texels: int = FABRIC_TEXELS) -> np.ndarray:
    """(texels, texels) plain-weave shading in ~[0.8, 1]: alternating warp and weft floats,
    per-thread brightness (uneven yarn) and a soft mottle, all within ±12 %, so the weave alone
    keeps the cloth one colour and the Gabor bank (λ ≈ 20 px) ignores it."""
    rng = np.random.default_rng(1234)
    i, j = np.mgrid[0:texels, 0:texels]
    over = ((i // 2 + j // 2) % 2).astype(float)  # which yarn lies on top in each 2×2 cell
    warp, weft = rng.normal(0, 0.04, texels)[j], rng.normal(0, 0.04, texels)[i]
    across = np.cos(np.pi * (np.where(over > 0, i, j) % 2 - 0.5))  # yarn crown bright, gaps dark
    mottle = 0.03 * _smooth_noise(rng, texels, 32)
    return np.clip(0.90 + 0.06 * across + np.where(over > 0, warp, weft) + mottle, 0.0, 1.0)


def print_pattern(name: str, texels: int = FABRIC_TEXELS) -> np.ndarray:
    """(texels, texels) luminance factor of a print in [1 − PRINT_DEPTH, 1], soft-edged (a printed
    or woven pattern is never pixel-sharp). Periods are what such fabrics have: a 25 mm gingham
    check, 12 mm stripes on the bias, 8 mm dots every 24 mm."""
    i, j = np.mgrid[0:texels, 0:texels].astype(float)
    per_mm = texels / 400.0
    if name == "plain":
        return np.ones((texels, texels))
    if name == "gingham":  # two crossing sets of bands: where both cross the tone is darkest
        band = lambda x: 0.5 + 0.5 * np.tanh(4 * np.sin(2 * np.pi * x / (25 * per_mm)))  # noqa: E731
        dark = 0.5 * (band(i) + band(j))
    elif name == "stripes":
        dark = 0.5 + 0.5 * np.tanh(4 * np.sin(2 * np.pi * (i + j) / np.sqrt(2) / (12 * per_mm)))
    elif name == "dots":
        pitch = 24 * per_mm
        distance = np.hypot((i % pitch) - pitch / 2, (j % pitch) - pitch / 2)
        dark = 0.5 - 0.5 * np.tanh((distance - 4 * per_mm) / (0.6 * per_mm))
    else:
        raise ValueError(f"unknown print {name!r}")
    return 1.0 - PRINT_DEPTH * dark


def table_finish(name: str, texels: int = TABLE_TEXELS) -> np.ndarray:
    """(texels, texels) luminance factor of a table top in ~[0.8, 1.05]: laminate with a fine
    wood-like grain, felt with a soft mottle, linoleum with speckle."""
    rng = np.random.default_rng([TABLES.index(name), 99])
    i = np.mgrid[0:texels, 0:texels][0].astype(float)
    if name == "laminate":
        wobble = 6 * _smooth_noise(rng, texels, 64)
        grain = np.sin(2 * np.pi * (i + wobble) / 9.0) * (0.5 + 0.5 * _smooth_noise(rng, texels, 32))
        return 0.95 + 0.05 * grain + 0.03 * _smooth_noise(rng, texels, 128)
    if name == "felt":
        return 0.95 + 0.07 * _smooth_noise(rng, texels, 16) + 0.02 * rng.normal(0, 1, (texels, texels))
    if name == "linoleum":  # flecks 3–4 texels wide: single-texel ones alias into rows of dots
        flecks = (rng.random((texels // 4, texels // 4)) < 0.05) * rng.choice(
            [-0.15, 0.1], (texels // 4,) * 2
        )
        speckle = np.kron(flecks, np.ones((4, 4)))
        return 0.95 + speckle + 0.03 * _smooth_noise(rng, texels, 64)
    raise ValueError(f"unknown table finish {name!r}")


def as_rgb_texels(luminance: np.ndarray) -> np.ndarray:
    grey = np.clip(luminance / max(1.0, float(luminance.max())), 0.0, 1.0) * 255
    return np.repeat(grey[..., None], 3, axis=2).astype(np.uint8)


def assets_xml() -> str:
    """The MJCF `<asset>` entries of every print and table finish (placeholders `paint` fills)."""
    lines = [
        f'    <texture name="fabric_{name}" type="2d" builtin="flat" width="{FABRIC_TEXELS}" '
        f'height="{FABRIC_TEXELS}" rgb1="1 1 1"/>'
        for name in PRINTS
    ]
    red, green, blue = FABRIC_COLOURS[0]
    lines.append(
        f'    <material name="cloth" texture="fabric_plain" rgba="{red} {green} {blue} 1" specular="0.1" '
        'shininess="0.2"/>'
    )
    for name in TABLES:
        lines.append(
            f'    <texture name="table_{name}" type="2d" builtin="flat" width="{TABLE_TEXELS}" '
            f'height="{TABLE_TEXELS}" rgb1="1 1 1"/>\n'
            f'    <material name="table_{name}" texture="table_{name}" texrepeat="2 2" texuniform="true" '
            f'rgba="{TABLE_TINTS[0][0]} {TABLE_TINTS[0][1]} {TABLE_TINTS[0][2]} 1" specular="0.05" '
            f'shininess="0.1"/>'
        )
    return "\n".join(lines)


def paint(model: mujoco.MjModel) -> None:
    """Fill the placeholder textures (before any renderer uploads them: MjModel textures are plain
    arrays until then)."""
    cloth = weave()
    textures = [(f"fabric_{n}", cloth * print_pattern(n)) for n in PRINTS]
    textures += [(f"table_{n}", table_finish(n)) for n in TABLES]
    for name, luminance in textures:
        texture = model.texture(name)
        start = int(model.tex_adr[texture.id])
        texels = as_rgb_texels(luminance).reshape(-1)
        model.tex_data[start : start + texels.size] = texels


def apply_appearance(model: mujoco.MjModel, seed: int) -> None:
    """Dress the scene for a task seed: fabric print, colour and sheen, table finish and tint, and
    the light (sun direction and brightness, ambient)."""
    rng = np.random.default_rng([seed, 77])
    sun = model.light("sun").id
    azimuth, tilt = rng.uniform(0, 2 * np.pi), rng.uniform(0.25, 0.6)
    model.light_dir[sun] = [np.cos(azimuth) * tilt, np.sin(azimuth) * tilt, -1.0]
    model.light_diffuse[sun] = [rng.uniform(0.55, 0.75)] * 3
    model.vis.headlight.ambient[:] = [rng.uniform(0.10, 0.20)] * 3
    cloth = model.material("cloth").id  # the flex's material is fixed at compile time; its texture is not
    model.mat_texid[cloth, mujoco.mjtTextureRole.mjTEXROLE_RGB] = model.texture(
        f"fabric_{PRINTS[int(rng.integers(len(PRINTS)))]}"
    ).id
    model.mat_rgba[cloth, :3] = FABRIC_COLOURS[int(rng.integers(len(FABRIC_COLOURS)))]
    model.mat_specular[cloth] = rng.uniform(0.05, 0.25)
    table = model.material(f"table_{TABLES[int(rng.integers(len(TABLES)))]}").id
    model.geom_matid[model.geom("table").id] = table
    model.mat_rgba[table, :3] = TABLE_TINTS[int(rng.integers(len(TABLE_TINTS)))]
