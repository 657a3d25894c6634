"""Regenerates the example frames of docs/simulate.md: .venv/bin/python docs/img/frames/make_frames.py"""
import cv2, numpy as np
from semloc.sim.render import Renderer

def depth_png(depth):
    d = cv2.applyColorMap(np.clip(depth / 8000 * 255, 0, 255).astype(np.uint8), cv2.COLORMAP_TURBO)
    d[depth == 0] = 0  # no reading: black
    return d

r = Renderer(None, 320, 240, seed=1)
rng = np.random.default_rng(2024)
picks = {"laboratory": ["monitor", "chair"], "classroom": ["whiteboard", "table"], "garage": ["bicycle", "shelf"],
         "office": ["cabinet", "sofa"], "kitchen": ["sink", "table"], "corridor": ["door", "sofa"]}
for scene, classes in picks.items():
    rows = []
    for k, cls in enumerate(classes):
        fr = r.render_view(scene, cls, [1.8, 2.6][k], rng, extra_objects=[] if k == 0 else ["chair" if scene != "garage" else "cabinet"])
        rows.append(np.hstack([fr.color[:, :, ::-1], depth_png(fr.depth)]))
    cv2.imwrite(f"docs/img/frames/{scene}.png", np.vstack(rows), [cv2.IMWRITE_PNG_COMPRESSION, 9])
