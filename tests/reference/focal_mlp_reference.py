#!/usr/bin/python3
# SPDX-License-Identifier: BSD-3-Clause
"""Reference values for regionmem's MLP head: loss and every parameter gradient of a fixed tiny
network, computed with PyTorch autograd and torchvision.ops.sigmoid_focal_loss.

Run with Debian's python3-torch / python3-torchvision:
    /usr/bin/python3 tests/reference/focal_mlp_reference.py > tests/reference/focal_mlp_fixture.json

The network, inputs and targets are generated here by a closed-form formula (no RNG, so the
fixture does not depend on torch's generator) and written into the fixture, so the C++ test
(tests/test_predict_gradients.cpp) needs no Python.

Loss (regionmem's, see include/regionmem/predict/mlp.hpp):
    L = (1/B) * sum_b w[y_b] * sum_c FL(z_bc, onehot_bc)
torchvision's alpha is set to -1 (disabled): the class-balanced weight w (effective number,
Cui et al. 2019, normalised to sum R) replaces the alpha balancing and is applied here per row.
"""
import json
import math
import sys

import torch
import torchvision
from torchvision.ops import sigmoid_focal_loss

torch.set_default_dtype(torch.float64)


def value(k, scale):
    # deterministic, irregular values in [-scale, scale]
    return scale * math.sin(1.7 * k + 0.3 * math.cos(0.9 * k))


def make_case(name, widths, batch, gamma, beta, targets, input_scale):
    counter = [0]

    def next_value(scale):
        counter[0] += 1
        return value(counter[0], scale)

    layers = []
    for fan_in, fan_out in zip(widths[:-1], widths[1:]):
        bound = 1.0 / math.sqrt(fan_in)
        w = torch.tensor([[next_value(2 * bound) for _ in range(fan_in)] for _ in range(fan_out)], requires_grad=True)
        b = torch.tensor([next_value(bound) for _ in range(fan_out)], requires_grad=True)
        layers.append((w, b))
    x = torch.tensor([[next_value(input_scale) for _ in range(widths[0])] for _ in range(batch)])
    r = widths[-1]
    counts = [targets.count(c) for c in range(r)]
    eff = [(1.0 - beta ** n) / (1.0 - beta) for n in counts]
    cw = [1.0 / e for e in eff]
    s = sum(cw)
    cw = [c * r / s for c in cw]

    h = x
    for i, (w, b) in enumerate(layers):
        h = torch.nn.functional.linear(h, w, b)
        if i + 1 < len(layers):
            h = torch.relu(h)
    logits = h
    logits.retain_grad()
    onehot = torch.nn.functional.one_hot(torch.tensor(targets), r).to(torch.float64)
    per_element = sigmoid_focal_loss(logits, onehot, alpha=-1, gamma=gamma, reduction="none")
    row_w = torch.tensor([cw[t] for t in targets])
    loss = (per_element.sum(dim=1) * row_w).sum() / batch
    loss.backward()

    return {
        "name": name,
        "widths": widths,
        "gamma": gamma,
        "beta": beta,
        "targets": targets,
        "class_weights": cw,
        "inputs": x.tolist(),
        "layers": [{"weight": w.detach().tolist(), "bias": b.detach().tolist()} for w, b in layers],
        "loss": loss.item(),
        "grad_logits": logits.grad.tolist(),
        "grad_layers": [{"weight": w.grad.tolist(), "bias": b.grad.tolist()} for w, b in layers],
    }


def main():
    cases = [
        make_case("gamma2_two_hidden", [5, 4, 3, 3], 6, 2.0, 0.999, [0, 1, 2, 0, 0, 1], 1.5),
        make_case("gamma1.5_large_logits", [4, 6, 4], 5, 1.5, 0.9, [3, 3, 1, 0, 2], 6.0),
        make_case("gamma0_no_hidden", [3, 2], 4, 0.0, 0.0, [0, 1, 1, 1], 2.0),
    ]
    doc = {
        "schema": "regionmem.reference.focal_mlp/1",
        "generator": "tests/reference/focal_mlp_reference.py",
        "torch": torch.__version__,
        "torchvision": torchvision.__version__,
        "cases": cases,
    }
    json.dump(doc, sys.stdout, indent=1)
    sys.stdout.write("\n")


if __name__ == "__main__":
    main()
