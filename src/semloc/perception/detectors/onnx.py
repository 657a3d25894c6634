"""The ``onnx`` backend: a YOLO-family ONNX model run by OpenCV's DNN module (``cv2.dnn.readNetFromONNX``).

Supported output layouts (the first output of the network; L = the model's labels):

* **v5-style** ``[1, N, 5 + L]``: per candidate (cx, cy, w, h, objectness, L class scores); confidence of a
  label = objectness × its score (YOLOv5, YOLOv7 and other anchor-based exports);
* **v8-style** ``[1, 4 + L, N]``: (cx, cy, w, h, L class scores) per column, i.e. transposed, no objectness
  (YOLOv8, YOLO11 and the other anchor-free Ultralytics exports).

Boxes are in pixels of the network input; scores in [0, 1] (the exporters apply the sigmoid). Preprocessing is
Ultralytics' letterbox: the RGB image scaled to fit the input keeping its aspect ratio, padded with grey 114 on
both sides, divided by 255, NCHW; boxes are scaled back through the same ratio and padding. Label scores go
through the class map (labels mapping to one class add up), a box's class is its best mapped class and its
confidence that class's score; boxes under ``conf_threshold`` are dropped, then non-maximum suppression per
map class (``cv2.dnn.NMSBoxesBatched``, IoU ``nms_threshold``). The input size is read from the model's input
shape; a model with a dynamic shape takes ``input_size``. Label names come from the class map's ``names`` or
the model's ``names`` metadata (Ultralytics writes it). Everything wrong with the file, the layout or the names
is a :class:`semloc.perception.ModelError` at load time, with one line naming the file.
"""
from __future__ import annotations

import ast
import os
import time
from dataclasses import dataclass, field
from typing import Optional, Sequence

import numpy as np

from semloc.core.detection import Detection
from semloc.perception.detectors.base import Detector, check_images, intrinsics_tuple, position_from_depth
from semloc.perception.detectors.classmap import ClassMap
from semloc.perception.model_io import ModelError, read_bytes

__all__ = ["OnnxDetector", "OnnxInfo", "inspect_onnx", "letterbox", "parse_input_size"]

PAD = 114  # letterbox grey (Ultralytics)
LAYOUTS = ("auto", "v5", "v8")


# ------------------------------------------------------------------ the file itself (protobuf, no onnx package)

@dataclass
class OnnxInfo:
    """What semloc reads from an ONNX file without the onnx package: the graph's (first non-initializer) input,
    its shape (ints; a str or None for a dynamic dimension) and the model's metadata_props."""

    input_name: str
    input_shape: list
    metadata: dict = field(default_factory=dict)
    opsets: dict = field(default_factory=dict)


def _varint(buf, i: int):
    shift = result = 0
    while True:
        if i >= len(buf):
            raise ValueError(f"truncated varint at byte {i}")
        b = buf[i]
        i += 1
        result |= (b & 0x7F) << shift
        if not b & 0x80:
            return result, i
        shift += 7
        if shift > 63:
            raise ValueError(f"bad varint at byte {i}")


def _fields(buf, start: int, end: int):
    """(field number, wire type, value) of one protobuf message in buf[start:end]; length-delimited values
    are (start, end) offsets, so a large initializer is skipped, not copied."""
    i = start
    while i < end:
        key, i = _varint(buf, i)
        fn, wt = key >> 3, key & 7
        if wt == 0:
            v, i = _varint(buf, i)
        elif wt == 1:
            v, i = i, i + 8
        elif wt == 2:
            n, i = _varint(buf, i)
            v, i = (i, i + n), i + n
        elif wt == 5:
            v, i = i, i + 4
        else:
            raise ValueError(f"wire type {wt} at byte {i}")
        if i > end or fn == 0:
            raise ValueError(f"field {fn} runs past its message (byte {i} of {end})")
        yield fn, wt, v


def _text(buf, span) -> str:
    return bytes(buf[span[0]:span[1]]).decode("utf-8", "replace")


def _shape(buf, span) -> Optional[list]:
    """TypeProto → tensor_type(1) → shape(2) → dim(1) → dim_value(1) | dim_param(2)."""
    for fn, wt, v in _fields(buf, *span):
        if fn == 1 and wt == 2:  # tensor_type
            for fn2, wt2, v2 in _fields(buf, *v):
                if fn2 == 2 and wt2 == 2:  # shape
                    dims = []
                    for fn3, wt3, v3 in _fields(buf, *v2):
                        if fn3 == 1 and wt3 == 2:
                            d = None
                            for fn4, wt4, v4 in _fields(buf, *v3):
                                if fn4 == 1 and wt4 == 0:
                                    d = int(v4)
                                elif fn4 == 2 and wt4 == 2:
                                    d = _text(buf, v4)
                            dims.append(d)
                    return dims
            return None
    return None


def inspect_onnx(path: str) -> OnnxInfo:
    """Read the input and the metadata of an ONNX file; ModelError when it is not one."""
    data = memoryview(read_bytes(path, "ONNX model"))
    try:
        graph, meta, opsets, ir = None, {}, {}, None
        for fn, wt, v in _fields(data, 0, len(data)):
            if fn == 1 and wt == 0:
                ir = v
            elif fn == 7 and wt == 2:
                graph = v
            elif fn == 8 and wt == 2:  # opset_import: domain(1), version(2)
                dom, ver = "", None
                for f2, w2, v2 in _fields(data, *v):
                    if f2 == 1 and w2 == 2:
                        dom = _text(data, v2)
                    elif f2 == 2 and w2 == 0:
                        ver = v2
                opsets[dom] = ver
            elif fn == 14 and wt == 2:  # metadata_props: key(1), value(2)
                kv = {f2: _text(data, v2) for f2, w2, v2 in _fields(data, *v) if w2 == 2}
                if 1 in kv:
                    meta[kv[1]] = kv.get(2, "")
        if graph is None or ir is None:
            raise ValueError("no graph" if graph is None else "no ir_version")
        inits, inputs = set(), []
        for fn, wt, v in _fields(data, *graph):
            if fn == 5 and wt == 2:  # initializer: TensorProto, name = 8
                for f2, w2, v2 in _fields(data, *v):
                    if f2 == 8 and w2 == 2:
                        inits.add(_text(data, v2))
            elif fn == 11 and wt == 2:  # input: ValueInfoProto name(1) type(2)
                name, shape = "", None
                for f2, w2, v2 in _fields(data, *v):
                    if f2 == 1 and w2 == 2:
                        name = _text(data, v2)
                    elif f2 == 2 and w2 == 2:
                        shape = _shape(data, v2)
                inputs.append((name, shape))
    except ValueError as exc:
        raise ModelError(f"ONNX model {path} is not an ONNX file (protobuf parse failed: {exc})") from None
    real = [(n, s) for n, s in inputs if n not in inits]
    if not real:
        raise ModelError(f"ONNX model {path} has no input")
    if len(real) > 1:
        raise ModelError(f"ONNX model {path} has {len(real)} inputs ({', '.join(n for n, _ in real)}); a YOLO "
                         f"detector has one image input")
    name, shape = real[0]
    return OnnxInfo(name, list(shape) if shape is not None else [], meta, opsets)


def parse_input_size(text) -> Optional[tuple]:
    """"640" → (640, 640); "640x480" → (640, 480) (width × height); "" / None → None."""
    if text in (None, ""):
        return None
    if isinstance(text, int) and not isinstance(text, bool):
        text = str(text)
    parts = str(text).lower().replace("×", "x").split("x")
    try:
        vals = [int(p) for p in parts]
    except ValueError:
        vals = []
    if len(vals) not in (1, 2) or min(vals) < 32 or max(vals) > 8192:
        raise ModelError(f"input size {text!r}: expected N or WxH pixels (32..8192), e.g. 640 or 640x480")
    return (vals[0], vals[-1])


def _model_names(meta: dict, path: str) -> Optional[list]:
    text = meta.get("names")
    if text is None:
        return None
    try:
        v = ast.literal_eval(text)
    except (ValueError, SyntaxError):
        raise ModelError(f"ONNX model {path}: metadata 'names' is not a dict or list literal: {text[:60]!r}") from None
    if isinstance(v, dict):
        try:
            keys = sorted(int(k) for k in v)
        except (TypeError, ValueError):
            keys = []
        if keys != list(range(len(v))):
            raise ModelError(f"ONNX model {path}: metadata 'names' keys are not 0..{len(v) - 1}")
        return [str(v[k] if k in v else v[str(k)]) for k in keys]
    if isinstance(v, (list, tuple)):
        return [str(n) for n in v]
    raise ModelError(f"ONNX model {path}: metadata 'names' is a {type(v).__name__}, not a dict or list")


# ------------------------------------------------------------------ preprocessing

def letterbox(img: np.ndarray, size: tuple) -> tuple:
    """(image of ``size`` = (W, H), scale r, (left, top) padding): ``img`` scaled by r = min(W/w, H/h) keeping its
    aspect ratio, padded with grey 114 (half the slack on each side); a box (x, y) of the result is
    ((x − left)/r, (y − top)/r) in ``img``."""
    import cv2

    W, H = size
    h, w = img.shape[:2]
    r = min(W / w, H / h)
    nw, nh = int(round(w * r)), int(round(h * r))
    if (nw, nh) != (w, h):
        img = cv2.resize(img, (nw, nh), interpolation=cv2.INTER_LINEAR)
    dw, dh = (W - nw) / 2.0, (H - nh) / 2.0
    top, bottom = int(round(dh - 0.1)), int(round(dh + 0.1))
    left, right = int(round(dw - 0.1)), int(round(dw + 0.1))
    if top or bottom or left or right:
        img = cv2.copyMakeBorder(img, top, bottom, left, right, cv2.BORDER_CONSTANT, value=(PAD, PAD, PAD))
    return img, r, (left, top)


# ------------------------------------------------------------------ the detector

class OnnxDetector(Detector):
    """A YOLO-family ONNX model + a class map (see the module doc)."""

    name = "onnx"

    def __init__(self, path: str, class_map: Optional[ClassMap] = None, conf_threshold: float = 0.25,
                 nms_threshold: float = 0.45, input_size=None, probs: str = "top", layout: str = "auto"):
        import cv2

        if probs not in ("top", "scores"):
            raise ModelError(f"probs {probs!r}: expected 'top' or 'scores'")
        if layout not in LAYOUTS:
            raise ModelError(f"layout {layout!r}: expected one of {', '.join(LAYOUTS)}")
        for what, v in (("confidence threshold", conf_threshold), ("NMS threshold", nms_threshold)):
            if not (isinstance(v, (int, float)) and 0.0 <= float(v) <= 1.0):
                raise ModelError(f"{what} {v!r}: must be a number in [0, 1]")
        self.path = str(path)
        self.conf_threshold, self.nms_threshold = float(conf_threshold), float(nms_threshold)
        self.probs = probs
        info = inspect_onnx(self.path)
        self.info = info
        try:
            self.net = cv2.dnn.readNetFromONNX(self.path)
        except cv2.error as exc:
            why = str(exc).strip().splitlines()[-1] if str(exc).strip() else "unknown error"
            raise ModelError(f"ONNX model {self.path}: OpenCV's DNN module cannot load it ({_short_cv(why)})") from None
        self.size = self._input_size(info, parse_input_size(input_size))
        if class_map is None:
            class_map = ClassMap.load("coco")
        self.class_map = class_map.with_names(_model_names(info.metadata, self.path), f"ONNX model {self.path}")
        self.names = self.class_map.names
        self.layout = self._probe(layout)
        self.restrict(sorted(set(self.class_map.mapping.values()), key=list(self.class_map.mapping.values()).index),
                      self.class_map)

    # ---------------------------------------------------------------- set-up
    def _input_size(self, info: OnnxInfo, asked: Optional[tuple]) -> tuple:
        shape = info.input_shape
        if len(shape) != 4:
            raise ModelError(f"ONNX model {self.path}: input {info.input_name!r} has shape {shape}; a YOLO detector "
                             f"takes 1×3×H×W images")
        c, h, w = shape[1], shape[2], shape[3]
        if isinstance(c, int) and c != 3:
            raise ModelError(f"ONNX model {self.path}: input {info.input_name!r} has {c} channels, not 3 (RGB)")
        fixed = isinstance(h, int) and isinstance(w, int) and h > 0 and w > 0
        if fixed:
            if asked is not None and asked != (w, h):
                raise ModelError(f"ONNX model {self.path}: input size {asked[0]}x{asked[1]} differs from the model's "
                                 f"fixed input {w}x{h}; leave input_size unset")
            return (w, h)
        return asked or (640, 640)

    def _forward(self, blob: np.ndarray) -> np.ndarray:
        self.net.setInput(blob)
        out = self.net.forward()
        return out[0] if isinstance(out, (tuple, list)) else out

    def _probe(self, layout: str) -> str:
        """One forward pass on a grey image: the output layout is known (or refused) before the first frame."""
        import cv2

        W, H = self.size
        blob = np.full((1, 3, H, W), PAD / 255.0, np.float32)
        try:
            out = self._forward(blob)
        except cv2.error as exc:
            why = str(exc).strip().splitlines()[-1] if str(exc).strip() else "unknown error"
            raise ModelError(f"ONNX model {self.path}: OpenCV cannot run it on a {W}x{H} input "
                             f"({_short_cv(why)})") from None
        L = len(self.names)
        shape = list(out.shape)
        a = shape[-2] if len(shape) >= 2 else None
        b = shape[-1] if len(shape) >= 1 else None
        ok_shape = len(shape) == 3 and shape[0] == 1 or len(shape) == 2
        v5 = ok_shape and b == 5 + L
        v8 = ok_shape and a == 4 + L
        chosen = {"v5": v5, "v8": v8}
        if layout != "auto":
            if not chosen[layout]:
                raise ModelError(self._layout_error(shape, L, f" (layout {layout} was asked for)"))
            found = layout
        elif v5 and v8:
            raise ModelError(f"ONNX model {self.path}: output shape {shape} fits both the v5 and the v8 layout for "
                             f"{L} labels; set the layout explicitly")
        elif v5 or v8:
            found = "v5" if v5 else "v8"
        else:
            raise ModelError(self._layout_error(shape, L))
        scores = self._decode(out, found)[1]
        if scores.size and (float(scores.min()) < -1e-3 or float(scores.max()) > 1.0 + 1e-3):
            raise ModelError(f"ONNX model {self.path}: class scores outside [0, 1] ({float(scores.min()):.3g} .. "
                             f"{float(scores.max()):.3g}): the output looks like logits; export it with the "
                             f"final sigmoid (the exporters' default)")
        return found

    def _layout_error(self, shape, L, extra="") -> str:
        return (f"ONNX model {self.path}: output shape {shape} is not a supported layout{extra}: expected "
                f"[1, N, {5 + L}] (v5-style: box, objectness, {L} class scores) or [1, {4 + L}, N] (v8-style: box, "
                f"{L} class scores, transposed) for its {L} labels")

    # ---------------------------------------------------------------- vocabulary
    def restrict(self, classes: Sequence[str], class_map: ClassMap) -> None:
        self._classes = list(classes)
        self._map = class_map
        self._M = class_map.matrix(self._classes)

    def for_world(self, objects: Sequence[str], world: str = "the map") -> "OnnxDetector":
        cm = self.class_map.for_world(objects, world)
        new = object.__new__(type(self))
        new.__dict__.update(self.__dict__)
        targets = set(cm.mapping.values())
        new.restrict([c for c in objects if c in targets], cm)
        return new

    # ---------------------------------------------------------------- detection
    def _decode(self, out: np.ndarray, layout: str):
        """(boxes N×4 cx, cy, w, h in input pixels, label scores N×L) of one output tensor."""
        a = out.reshape(out.shape[-2], out.shape[-1])
        if layout == "v8":
            a = a.T
            return a[:, :4], a[:, 4:]
        return a[:, :4], a[:, 4:5] * a[:, 5:]

    def detect(self, color: np.ndarray, depth: Optional[np.ndarray] = None, intrinsics=None,
               timings: Optional[dict] = None) -> list:
        import cv2

        if depth is None:
            depth = np.zeros(np.asarray(color).shape[:2], np.uint16)
        color, depth = check_images(color, depth)
        H, W = depth.shape
        K = intrinsics_tuple(intrinsics, W, H)
        t0 = time.perf_counter()
        img, r, (left, top) = letterbox(color, self.size)
        blob = cv2.dnn.blobFromImage(img, 1.0 / 255.0)  # the image is RGB already: no channel swap
        out = self._forward(blob)
        t1 = time.perf_counter()
        boxes, scores = self._decode(out, self.layout)
        S = np.clip(scores @ self._M, 0.0, None) if self._M.shape[1] else np.zeros((len(scores), 0))
        dets = []
        if S.shape[1] and len(S):
            best = np.argmax(S, 1)
            conf = np.minimum(S[np.arange(len(S)), best], 1.0)
            ok = np.flatnonzero(conf >= self.conf_threshold)
            if ok.size:
                b = boxes[ok].astype(np.float64)
                x1 = np.clip((b[:, 0] - b[:, 2] / 2 - left) / r, 0, W)
                y1 = np.clip((b[:, 1] - b[:, 3] / 2 - top) / r, 0, H)
                x2 = np.clip((b[:, 0] + b[:, 2] / 2 - left) / r, 0, W)
                y2 = np.clip((b[:, 1] + b[:, 3] / 2 - top) / r, 0, H)
                rects = [(float(a), float(c), float(e - a), float(f - c)) for a, c, e, f in zip(x1, y1, x2, y2)]
                keep = cv2.dnn.NMSBoxesBatched(rects, conf[ok].astype(float).tolist(), best[ok].astype(int).tolist(),
                                               self.conf_threshold, self.nms_threshold)
                keep = np.asarray(keep, int).reshape(-1)
                order = keep[np.argsort(-conf[ok][keep], kind="stable")]
                for j in order:
                    i = ok[j]
                    bx0, by0 = int(round(x1[j])), int(round(y1[j]))
                    bx1, by1 = int(round(x2[j])), int(round(y2[j]))
                    if bx1 <= bx0 or by1 <= by0:
                        continue  # a box that lies in the padding only
                    bbox = (bx0, by0, bx1 - bx0, by1 - by0)
                    cls = self._classes[best[i]]
                    probs, p = None, float(conf[i])
                    if self.probs == "scores":
                        q = S[i] / S[i].sum()
                        probs = {c: float(v) for c, v in zip(self._classes, q) if v > 0}
                        p = probs[cls]
                    dets.append(Detection(cls=cls, p=p, probs=probs, bbox=bbox,
                                          position=position_from_depth(depth, bbox, K), source=self.name))
        t2 = time.perf_counter()
        if timings is not None:
            timings["network"] = timings.get("network", 0.0) + (t1 - t0)
            timings["postprocess"] = timings.get("postprocess", 0.0) + (t2 - t1)
        return dets

    def describe(self) -> dict:
        return {"detector": self.name, "path": self.path, "layout": self.layout, "input_size": list(self.size),
                "labels": len(self.names), "classes": self.classes, "class_map": self._map.describe(),
                "conf_threshold": self.conf_threshold, "nms_threshold": self.nms_threshold, "probs": self.probs}


def _short_cv(text: str) -> str:
    """OpenCV's error text without its source path prefix."""
    t = text.strip()
    if ": error: " in t:
        t = t.split(": error: ", 1)[1]
    return t[:200]
