"""Small ONNX networks with the YOLO output layouts, built on the spot (tests, benchmarks, a smoke test of an
install). They are stand-ins, not trained detectors. Needs the ``onnx`` package (``pip install onnx``, in the
test extras); semloc itself reads ONNX files without it.

* :func:`fixed_output_model`: the output is a given tensor of candidates (plus, optionally, the mean of one
  input channel times a gain, so a test can see what the preprocessing fed the network);
* :func:`conv_model`: a few random 3×3 convolutions at strides 2–16 and a 1×1 head, of realistic-ish cost
  (about 1.1 GMAC at 640×640), for the benchmark.
"""
from __future__ import annotations

from typing import Optional, Sequence

import numpy as np

__all__ = ["candidates_tensor", "conv_model", "fixed_output_model"]


def _onnx():
    try:
        import onnx
        from onnx import TensorProto, helper, numpy_helper
    except ImportError:  # pragma: no cover - the test extras install it
        raise ImportError("building ONNX test networks needs the onnx package: pip install onnx") from None
    return onnx, TensorProto, helper, numpy_helper


def candidates_tensor(boxes: Sequence[Sequence[float]], scores: Sequence[Sequence[float]], layout: str,
                      objectness: Optional[Sequence[float]] = None) -> np.ndarray:
    """The output tensor of candidates: boxes (cx, cy, w, h) in input pixels and label scores per candidate;
    ``layout`` "v5" → [1, N, 5 + L] (objectness default 1), "v8" → [1, 4 + L, N]."""
    b = np.asarray(boxes, np.float32).reshape(-1, 4)
    s = np.asarray(scores, np.float32).reshape(len(b), -1)
    if layout == "v5":
        obj = np.ones((len(b), 1), np.float32) if objectness is None else np.asarray(objectness, np.float32)[:, None]
        return np.concatenate([b, obj, s], 1)[None]
    if layout == "v8":
        return np.concatenate([b, s], 1).T[None].copy()
    raise ValueError(f"layout {layout!r}: v5 or v8")


def _save(model, path: str, names: Optional[Sequence[str]], opset: int) -> str:
    onnx = _onnx()[0]
    if names is not None:
        model.metadata_props.add(key="names", value=repr({i: n for i, n in enumerate(names)}))
    model.ir_version = 7 if opset <= 13 else 8
    onnx.checker.check_model(model)
    onnx.save(model, path)
    return path


def fixed_output_model(path: str, output: np.ndarray, input_hw=(320, 320), names: Optional[Sequence[str]] = None,
                       gain: Optional[np.ndarray] = None, channel: int = 0, opset: int = 12) -> str:
    """An ONNX file whose output is ``output`` (+ ``gain`` × the mean of input ``channel`` when given: a tensor
    of output's shape, e.g. 1 at a score and 0 elsewhere). ``input_hw``: (H, W) ints, or None entries for a
    dynamic input shape. ``names``: written as Ultralytics' ``names`` metadata."""
    onnx, TensorProto, helper, numpy_helper = _onnx()
    h, w = input_hw
    dims = [1, 3, h if h is not None else "height", w if w is not None else "width"]
    X = helper.make_tensor_value_info("images", TensorProto.FLOAT, dims)
    out = np.asarray(output, np.float32)
    Y = helper.make_tensor_value_info("output0", TensorProto.FLOAT, list(out.shape))
    sel = np.zeros((1, 3, 1, 1), np.float32)
    sel[0, channel] = 1.0
    inits = [numpy_helper.from_array(out, "k"), numpy_helper.from_array(sel, "sel"),
             numpy_helper.from_array(np.zeros(out.shape, np.float32) if gain is None
                                     else np.asarray(gain, np.float32).reshape(out.shape), "gain"),
             numpy_helper.from_array(np.array([1, 1, 1], np.int64), "shape3")]
    nodes = [helper.make_node("Conv", ["images", "sel"], ["c"]),           # 1×1×H×W: the chosen channel
             helper.make_node("GlobalAveragePool", ["c"], ["m4"]),          # 1×1×1×1: its mean
             helper.make_node("Reshape", ["m4", "shape3"], ["m"]),          # 1×1×1
             helper.make_node("Mul", ["m", "gain"], ["g"]),
             helper.make_node("Add", ["g", "k"], ["output0"])]
    graph = helper.make_graph(nodes, "yolo_fixed", [X], [Y], inits)
    return _save(helper.make_model(graph, opset_imports=[helper.make_opsetid("", opset)]), path, names, opset)


def conv_model(path: str, size: int = 640, labels: int = 80, layout: str = "v8", seed: int = 0,
               names: Optional[Sequence[str]] = None, opset: int = 12) -> str:
    """A random convolutional network of YOLO-like cost with a v5/v8-style output over ``labels`` labels:
    strides 2, 4, 8, 16 (16 → 32 → 64 → 128 channels, a 3×3 convolution each and a second at strides 4–16),
    a 1×1 head at stride 16, sigmoid scores biased low (few candidates pass a 0.25 threshold) and boxes
    scaled to input pixels. ``size`` × ``size`` input; N = (size/16)² candidates."""
    onnx, TensorProto, helper, numpy_helper = _onnx()
    rng = np.random.default_rng(seed)
    inits, nodes = [], []
    x, cin, k = "images", 3, 0

    def conv(x, cin, cout, stride, ksize=3, act=True):
        nonlocal k
        wname, bname, y = f"w{k}", f"b{k}", f"x{k}"
        std = np.sqrt(2.0 / (cin * ksize * ksize))
        inits.append(numpy_helper.from_array(rng.normal(0, std, (cout, cin, ksize, ksize)).astype(np.float32), wname))
        inits.append(numpy_helper.from_array(np.zeros(cout, np.float32), bname))
        pad = ksize // 2
        nodes.append(helper.make_node("Conv", [x, wname, bname], [y if not act else y + "c"], strides=[stride, stride],
                                      pads=[pad] * 4))
        if act:
            nodes.append(helper.make_node("Relu", [y + "c"], [y]))
        k += 1
        return y

    for cout, extra in ((16, False), (32, True), (64, True), (128, True)):
        x = conv(x, cin, cout, 2)
        cin = cout
        if extra:
            x = conv(x, cin, cin, 1)
    ch = 4 + labels if layout == "v8" else 5 + labels
    head = conv(x, cin, ch, 1, ksize=1, act=False)
    n = (size // 16) ** 2
    bias = np.zeros((1, ch, 1), np.float32)
    bias[0, 4:] = -4.0  # scores (and objectness) mostly low
    scale = np.ones((1, ch, 1), np.float32)
    scale[0, :2] = size
    scale[0, 2:4] = size / 4.0
    inits += [numpy_helper.from_array(np.array([1, ch, n], np.int64), "flat"),
              numpy_helper.from_array(bias, "hbias"), numpy_helper.from_array(scale, "hscale")]
    nodes += [helper.make_node("Reshape", [head, "flat"], ["r"]), helper.make_node("Add", ["r", "hbias"], ["rb"]),
              helper.make_node("Sigmoid", ["rb"], ["s"])]
    if layout == "v8":
        nodes.append(helper.make_node("Mul", ["s", "hscale"], ["output0"]))
        shape = [1, ch, n]
    else:
        nodes += [helper.make_node("Mul", ["s", "hscale"], ["t"]),
                  helper.make_node("Transpose", ["t"], ["output0"], perm=[0, 2, 1])]
        shape = [1, n, ch]
    X = helper.make_tensor_value_info("images", TensorProto.FLOAT, [1, 3, size, size])
    Y = helper.make_tensor_value_info("output0", TensorProto.FLOAT, shape)
    graph = helper.make_graph(nodes, "yolo_standin", [X], [Y], inits)
    return _save(helper.make_model(graph, opset_imports=[helper.make_opsetid("", opset)]), path, names, opset)
