#!/usr/bin/env python3
"""Writes tests/fixtures/googlenet_w16.onnx: a small ONNX file laid out like the ONNX model
zoo's bvlc_googlenet (initializers named `<caffe layer>_w_0` / `_b_0`, OIHW weights) for
rpnet-gpu's quick config at width 1/16, so the import path is tested without the 28 MB
download. Values are deterministic: weight element i of layer L is
sin(i * 0.37 + len(L)) * 0.1, bias element i is 0.01 * i. Half the tensors are stored as
raw_data, half as float_data (both appear in the wild). Also carries the zoo's classifier
(`loss3/classifier_w_0`), which the importer must ignore.

    pip install onnx==1.23.2 numpy
    python3 scripts/make_onnx_fixture.py
"""
import os
import numpy as np
import onnx
from onnx import helper, numpy_helper, TensorProto

WIDTH = 1 / 16

def ch(c):
    return max(1, int(round(c * WIDTH)))

def layers():
    out = []
    c = 3
    def conv(name, cin, cout, k):
        out.append((name, (ch(cout), cin, k, k)))
        return ch(cout)
    c = conv("conv1/7x7_s2", 3, 64, 7)
    c = conv("conv2/3x3_reduce", c, 64, 1)
    c = conv("conv2/3x3", c, 192, 3)
    table = [
        ("inception_3a", [64, 96, 128, 16, 32, 32]), ("inception_3b", [128, 128, 192, 32, 96, 64]),
        ("inception_4a", [192, 96, 208, 16, 48, 64]), ("inception_4b", [160, 112, 224, 24, 64, 64]),
        ("inception_4c", [128, 128, 256, 24, 64, 64]), ("inception_4d", [112, 144, 288, 32, 64, 64]),
        ("inception_4e", [256, 160, 320, 32, 128, 128]), ("inception_5a", [256, 160, 320, 32, 128, 128]),
        ("inception_5b", [384, 192, 384, 48, 128, 128]),
    ]
    for name, (c1, c3r, c3, c5r, c5, pp) in table:
        b1 = conv(f"{name}/1x1", c, c1, 1)
        r3 = conv(f"{name}/3x3_reduce", c, c3r, 1)
        b2 = conv(f"{name}/3x3", r3, c3, 3)
        r5 = conv(f"{name}/5x5_reduce", c, c5r, 1)
        b3 = conv(f"{name}/5x5", r5, c5, 5)
        b4 = conv(f"{name}/pool_proj", c, pp, 1)
        c = b1 + b2 + b3 + b4
    out.append(("loss3/classifier", (1000, c)))
    return out

inits = []
for k, (name, shape) in enumerate(layers()):
    n = int(np.prod(shape))
    w = (np.sin(np.arange(n) * 0.37 + len(name)) * 0.1).astype(np.float32).reshape(shape)
    b = (0.01 * np.arange(shape[0])).astype(np.float32)
    for suffix, arr in (("_w_0", w), ("_b_0", b)):
        if k % 2 == 0:
            inits.append(numpy_helper.from_array(arr, name + suffix))
        else:
            inits.append(helper.make_tensor(name + suffix, TensorProto.FLOAT, arr.shape, arr.flatten().tolist()))

x = helper.make_tensor_value_info("data_0", TensorProto.FLOAT, [1, 3, 64, 64])
y = helper.make_tensor_value_info("conv1/7x7_s2_1", TensorProto.FLOAT, [1, ch(64), 32, 32])
node = helper.make_node("Conv", ["data_0", "conv1/7x7_s2_w_0", "conv1/7x7_s2_b_0"], ["conv1/7x7_s2_1"], strides=[2, 2], pads=[3, 3, 3, 3])
graph = helper.make_graph([node], "googlenet_w16", [x], [y], initializer=inits)
model = helper.make_model(graph, producer_name="rpnet-gpu fixture", opset_imports=[helper.make_opsetid("", 9)])
onnx.checker.check_model(model)
path = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "tests", "fixtures", "googlenet_w16.onnx")
onnx.save(model, path)
print(f"wrote {path}: {len(inits)} initializers")
