"""Linear + ReLU as one oneDNN kernel for bf16 on the CPU, with the same numbers as the unfused ops.

Under bf16 autocast on the CPU, `nn.Linear` then `nn.ReLU` is an addmm and a separate pass
over its (batch x 512) output. At batch 4096 that output (4 MB in bf16) does not fit the
core's cache, so the bf16 ReLU pass can cost nearly as much as the matrix product. oneDNN
applies the bias and the ReLU as post-ops of its matmul, the way inductor does for inference.
The backward pass is written out with the ops autograd uses for addmm and ReLU
(`threshold_backward`, `g @ w`, `g.t() @ x`, `g.sum(0)`), so gradients, and with them whole
training runs, are bit-identical to the unfused layers (tested).
"""
from __future__ import annotations

import torch


def _probe() -> bool:
    # A private op of torch (inductor's CPU fusion uses it): probe it once, fall back without it.
    try:
        if not hasattr(torch, "get_autocast_dtype"):  # torch < 2.4 has only the per-device getters
            return False
        if not (torch.backends.mkldnn.is_available() and torch.ops.mkldnn._is_mkldnn_bf16_supported()):
            return False
        x = torch.ones(2, 3, dtype=torch.bfloat16)
        w = torch.ones(4, 3, dtype=torch.bfloat16)
        b = torch.zeros(4, dtype=torch.bfloat16)
        y = torch.ops.mkldnn._linear_pointwise(x, w, b, "relu", [], "")
        return y.shape == (2, 4) and bool((y == 3).all())
    except (AttributeError, RuntimeError):
        return False


AVAILABLE = _probe()
"""whether this torch build has oneDNN's fused bf16 linear on this CPU"""


class _LinearPointwise(torch.autograd.Function):
    """y = relu(x @ w.T + b) (or without the relu), all bf16."""

    @staticmethod
    def forward(ctx, x, weight, bias, relu: bool):
        y = torch.ops.mkldnn._linear_pointwise(x, weight, bias, "relu" if relu else "none", [], "")
        ctx.relu = relu
        ctx.save_for_backward(x, weight, y if relu else None)
        return y

    @staticmethod
    def backward(ctx, grad):
        x, weight, y = ctx.saved_tensors
        if ctx.relu:
            grad = _relu_backward(grad, y)
        # The products addmm's autograd computes, in the same order of operands.
        grad_x = grad @ weight if ctx.needs_input_grad[0] else None
        grad_w = grad.t() @ x if ctx.needs_input_grad[1] else None
        grad_b = grad.sum(0) if ctx.needs_input_grad[2] else None
        return grad_x, grad_w, grad_b, None


def _relu_backward(grad: torch.Tensor, y: torch.Tensor) -> torch.Tensor:
    """threshold_backward(grad, y, 0) for bf16 ReLU outputs y, on their bits as int16.

    A bf16 is positive exactly when its int16 bits are (sign bit clear, not +0), so the
    int16 op keeps the same elements and copies them bit for bit, and torch's integer kernel
    is the faster one. Only NaNs can differ: a NaN gradient keeps its payload here (the bf16
    kernel rewrites it), and a NaN output with its sign bit set would be dropped (a ReLU does
    not output one)."""
    if grad.dtype != torch.bfloat16 or y.dtype != torch.bfloat16:
        return torch.ops.aten.threshold_backward(grad, y, 0)
    bits = torch.ops.aten.threshold_backward(grad.view(torch.int16), y.view(torch.int16), 0)
    return bits.view(torch.bfloat16)


def linear_bf16(x: torch.Tensor, linear: torch.nn.Linear, relu: bool) -> torch.Tensor:
    """`linear` (then a ReLU) on x in bf16, as autocast would cast it; gradients reach the fp32 weights."""
    bf16 = torch.bfloat16
    return _LinearPointwise.apply(x.to(bf16), linear.weight.to(bf16), linear.bias.to(bf16), relu)


def applies(x: torch.Tensor) -> bool:
    """Whether a forward on x runs under CPU bf16 autocast, where the fused kernel gives autocast's numbers."""
    return (AVAILABLE and x.device.type == "cpu" and torch.is_autocast_enabled("cpu")
            and torch.get_autocast_dtype("cpu") == torch.bfloat16)
