"""A synthetic DNG whose pixels are twice as wide as tall (DNG DefaultScale 2:1, LibRaw's
pixel_aspect 2), for the tests of the figures and of the demosaiced modes' refusal."""

import json

from estimator.synth import scenes as synth


def nonsquare_dng(folder, width=96, height=64, stem="wide"):
    """(DNG path, regions path) of a grey scene written with DefaultScale = (2, 1)."""
    from pidng.core import DNGTags, Tag

    plain = DNGTags.set

    def with_scale(self, tag, value):
        plain(self, tag, value)
        if tag == Tag.DNGVersion:  # set once per file: add the scale beside it
            plain(self, Tag.DefaultScale, [[2, 1], [1, 1]])

    scene = synth.render_scene(synth.SceneSpec(width=width, height=height), synth.CameraSpec())
    DNGTags.set = with_scale
    try:
        data = synth.dng_bytes(scene.counts, scene.camera)
    finally:
        DNGTags.set = plain
    path, side = folder / f"{stem}.dng", folder / f"{stem}.json"
    path.write_bytes(data)
    side.write_text(json.dumps(scene.regions))
    return path, side
