"""Reference renders from an independent path tracer (Mitsuba 3, scalar_rgb), for issue 25.

Grey ground (albedo 0.5) under a uniform sky of radiance 1 and a sun disk of known size and
radiance, a black square plate at a height; an orthographic camera looks at the ground from
the south, tilted so that it sees the shadow under the plate. The sun is a flat disk of area
emitter far away (Mitsuba's sphere emitter quantises 1 - cos(alpha) in float32, issue 25), so
its solid angle is exactly ``2 pi (1 - D / sqrt(D^2 + R^2))``. Each render's position AOV
picks the regions (ground rectangles); the EXR (half float) and a sidecar (regions, geometry,
truth) go to tests/data/mitsuba/. Run: ``pip install mitsuba; python docs/mitsuba_reference.py``
(about a minute per scene on two cores); the tests read the files, not the renderer.
"""

import json
import math
import os
import sys

import numpy as np

OUT = os.path.join(os.path.dirname(__file__), "..", "tests", "data", "mitsuba")
#: name -> (plate side [m], plate height [m], sun zenith [deg], sky)
SCENES = {"plate030_z00": (0.3, 1.0, 0.0, "uniform"), "plate030_z30": (0.3, 1.0, 30.0, "uniform"),
          "plate060_z00": (0.6, 1.0, 0.0, "uniform"),
          "plate030_z00_clear": (0.3, 1.0, 0.0, "clear"), "plate030_z30_clear": (0.3, 1.0, 30.0, "clear")}
#: The clear sky's lat-long map (CIE type 12 from estimator.scene.sky, the sun in the south).
ENVMAP = (1024, 512)
SIZE, SPP, TILT_DEG, HALF_VIEW = (320, 240), 256, 50.0, 0.5
K, SUN_RADIUS_DEG, SUN_DISTANCE = 300_000.0, 0.2666, 1.0e4


def _envmap_directions(width, height):
    """World directions (x east, y north, z up) of a Mitsuba envmap's pixels, with its
    to_world of +90 deg about x. Checked by :func:`check_orientation`."""
    u = (np.arange(width) + 0.5) / width
    v = (np.arange(height) + 0.5) / height
    phi, theta = np.meshgrid((u - 0.5) * 2 * math.pi, v * math.pi)
    local = np.stack([-np.sin(theta) * np.sin(phi), np.cos(theta), np.sin(theta) * np.cos(phi)])
    rot = np.array([[1.0, 0, 0], [0, 0, -1.0], [0, 1.0, 0]])  # +90 deg about x: local y -> z
    return np.einsum("ij,jhw->ihw", rot, local), theta


def _clear_sky(zenith_deg):
    """(RGB bitmap array, horizontal irradiance) of CIE type 12, relative to its zenith."""
    from estimator.scene.sky import relative_luminance
    d, theta = _envmap_directions(*ENVMAP)
    z = np.arccos(np.clip(d[2], -1, 1))
    az = np.arctan2(d[0], d[1])
    lum = np.where(d[2] > 0, relative_luminance(12, np.minimum(z, math.pi / 2), az,
                                                math.radians(zenith_deg), math.pi), 0.0)
    w = (2 * math.pi / ENVMAP[0]) * (math.pi / ENVMAP[1]) * np.sin(theta)
    e = float((lum * np.clip(d[2], 0, None) * w).sum())
    lum = lum * (math.pi / e)  # the whole sky's horizontal irradiance: pi, as the uniform sky's
    return np.repeat(lum[..., None], 3, axis=2).astype(np.float32), math.pi


def check_orientation(mi):
    """The envmap's orientation by irradiance: a bright spot in the east (north) must light
    ground east (north) of a tall wall and not ground west (south) of it."""
    T = mi.ScalarTransform4f
    d, theta = _envmap_directions(256, 128)
    for spot, wall, sel in (((1, 0), ([0.3, 0, 2.5], [0, 1, 0]), lambda im: (im[:, 24:], im[:, :9])),
                            ((0, 1), ([0, 0.3, 2.5], [1, 0, 0]), lambda im: (im[:8], im[24:]))):
        c = np.array([0.766 * spot[0], 0.766 * spot[1], 0.643])  # zenith 50 deg
        img = np.exp(-((d - c[:, None, None]) ** 2).sum(axis=0) / 0.02)
        scene = mi.load_dict({"type": "scene", "integrator": {"type": "direct"},
            "sensor": {"type": "orthographic", "to_world": T().look_at(origin=[0, 0, 5], target=[0, 0, 0],
                                                                    up=[0, 1, 0]) @ T().scale([2, 2, 1]),
                       "film": {"type": "hdrfilm", "width": 32, "height": 32, "rfilter": {"type": "box"}},
                       "sampler": {"type": "independent", "sample_count": 32}},
            "sky": {"type": "envmap", "bitmap": mi.Bitmap(np.repeat(img[..., None], 3, 2).astype(np.float32)),
                    "to_world": T().rotate([1, 0, 0], 90)},
            "ground": {"type": "rectangle", "to_world": T().scale([10, 10, 1]),
                       "bsdf": {"type": "diffuse", "reflectance": {"type": "rgb", "value": 1.0}}},
            "wall": {"type": "rectangle", "to_world": T().translate(wall[0]) @ T().rotate(wall[1], 90)
                     @ T().scale([2.5 if wall[1][1] else 10, 10 if wall[1][1] else 2.5, 1]),
                     "bsdf": {"type": "diffuse", "reflectance": {"type": "rgb", "value": 0.0}}}})
        lit, dark = sel(np.array(mi.render(scene))[..., 0])
        assert lit.mean() > 100 * dark.mean(), "the envmap's orientation is not the one assumed"


def _scene(mi, side, height, zenith_deg, sky="uniform"):
    T = mi.ScalarTransform4f
    z = math.radians(zenith_deg)
    sun = np.array([0.0, -math.sin(z), math.cos(z)])  # the sun in the south
    tilt = math.radians(TILT_DEG)
    view = np.array([0.0, math.sin(tilt), -math.cos(tilt)])  # from the south, looking north
    radius = SUN_DISTANCE * math.tan(math.radians(SUN_RADIUS_DEG))
    cy = -height * math.tan(z)  # the plate towards the sun: its shadow centred on the origin
    return {
        "type": "scene",
        "integrator": {"type": "aov", "aovs": "pp:position",
                       "img": {"type": "direct", "emitter_samples": 4, "bsdf_samples": 1}},
        "sensor": {"type": "orthographic",
                   "to_world": T().look_at(origin=(-view * 20).tolist(), target=[0, 0, 0],
                                           up=[0, 0, 1]) @ T().scale([HALF_VIEW, HALF_VIEW, 1]),
                   "film": {"type": "hdrfilm", "width": SIZE[0], "height": SIZE[1],
                            "rfilter": {"type": "box"}, "pixel_format": "rgb"},
                   "sampler": {"type": "independent", "sample_count": SPP}},
        "sky": ({"type": "constant", "radiance": {"type": "rgb", "value": 1.0}} if sky == "uniform"
                else {"type": "envmap", "bitmap": mi.Bitmap(_clear_sky(zenith_deg)[0]),
                      "to_world": T().rotate([1, 0, 0], 90)}),
        "sun": {"type": "disk",
                "to_world": T().look_at(origin=(sun * SUN_DISTANCE).tolist(), target=[0, 0, 0],
                                        up=[1, 0, 0]) @ T().scale([radius, radius, 1]),
                "emitter": {"type": "area", "radiance": {"type": "rgb", "value": K}}},
        "ground": {"type": "rectangle", "to_world": T().scale([10, 10, 1]),
                   "bsdf": {"type": "diffuse", "reflectance": {"type": "rgb", "value": 0.5}}},
        "plate": {"type": "rectangle",
                  "to_world": T().translate([0, cy, height]) @ T().scale([side / 2, side / 2, 1]),
                  "bsdf": {"type": "diffuse", "reflectance": {"type": "rgb", "value": 0.0}}},
    }, radius


def _rect(pos, x0, x1, y0, y1):
    """Pixel rectangle [c0, r0, c1, r1) of ground points inside x0..x1, y0..y1 (z = 0)."""
    on = (np.abs(pos[..., 2]) < 1e-3) & (pos[..., 0] > x0) & (pos[..., 0] < x1) & (
        pos[..., 1] > y0) & (pos[..., 1] < y1)
    rows, cols = np.nonzero(on)
    return [int(cols.min()) + 1, int(rows.min()) + 1, int(cols.max()), int(rows.max())]


def _ground(pos, rect):
    """(centre, extent) in metres of the ground a pixel rectangle covers."""
    c0, r0, c1, r1 = rect
    p = pos[r0:r1, c0:c1]
    x0, x1, y0, y1 = p[..., 0].min(), p[..., 0].max(), p[..., 1].min(), p[..., 1].max()
    return ((x0 + x1) / 2, (y0 + y1) / 2), [float(x1 - x0), float(y1 - y0)]


def render(mi, name, side, height, zenith_deg, sky="uniform"):
    import OpenImageIO as oiio  # the EXR writer the package already uses
    desc, radius = _scene(mi, side, height, zenith_deg, sky)
    img = np.array(mi.render(mi.load_dict(desc)), dtype=np.float64)
    rgb, pos = img[..., :3], img[..., 3:6]
    pen = height * 2 * math.radians(SUN_RADIUS_DEG) / math.cos(math.radians(zenith_deg)) ** 2
    m = pen + 0.012  # clear of the penumbra by a pixel or two
    h = side / 2
    shadow = _rect(pos, -h + m, h - m, -h + m, h - m)
    lit = _rect(pos, h + m, h + m + 2 * (h - m), -h + m, h - m)
    omega = 2 * math.pi * (1 - SUN_DISTANCE / math.hypot(SUN_DISTANCE, radius))
    cy = -height * math.tan(math.radians(zenith_deg))
    (sx, sy), s_ext = _ground(pos, shadow)
    (lx, ly), l_ext = _ground(pos, lit)  # the lit rectangle may be cut by the image's edge
    geometry = {"shadow": {"plate": {"width": side, "length": side, "height": height,
                                     "x": -sx, "y": cy - sy, "albedo": 0.0}},
                "lit": {"plate": {"width": side, "length": side, "height": height,
                                  "x": -lx, "y": cy - ly, "albedo": 0.0}},
                "extent": {"shadow": s_ext, "lit": l_ext}}
    doc = {"format": "estimator-scene/1", "image": f"{name}.exr",
           "regions": {"lit": [{"rect": lit}], "shadow": [{"rect": shadow}]},
           "geometry": geometry,
           "truth": {"solid_angle_sr": omega, "luminance_ratio": K, "sun_zenith_deg": zenith_deg,
                     "sky": sky, "sun_azimuth_deg": 180.0, "renderer": f"mitsuba {mi.__version__}",
                     "samples_per_pixel": SPP}}
    os.makedirs(OUT, exist_ok=True)
    spec = oiio.ImageSpec(SIZE[0], SIZE[1], 3, "half")
    out = oiio.ImageOutput.create(os.path.join(OUT, f"{name}.exr"))
    out.open(os.path.join(OUT, f"{name}.exr"), spec)
    out.write_image(rgb.astype(np.float32))
    out.close()
    with open(os.path.join(OUT, f"{name}.json"), "w") as f:
        f.write(json.dumps(doc, indent=1) + "\n")
    return doc


def main(names=None):
    import mitsuba as mi
    mi.set_variant("scalar_rgb")
    check_orientation(mi)
    for name in names or SCENES:
        doc = render(mi, name, *SCENES[name])
        print(name, doc["regions"], doc["truth"]["solid_angle_sr"])


if __name__ == "__main__":
    main(sys.argv[1:])
