"""User-typed goal expressions, parsed into an AST, checked against an allowlist, compiled to torch.

`mean(x) - 0.5*y[-1]` or `sum(sqrt(diff(x)**2 + diff(y)**2))`: names are the scene's state dims,
each a [B, H] tensor over the plan's steps; the result must be one number per plan. Nothing here
calls `eval` or `exec`: the tree is walked node by node and anything not on the allowlist
(attribute access, lambdas, comprehensions, keyword arguments, strings, unknown names, exponents
that are not small constants) is refused with an error naming the offending token.
"""

from __future__ import annotations

import ast
import math
from collections.abc import Callable

import torch

from dog_core.errors import DogError

MAX_LENGTH = 400
MAX_DEPTH = 32
MAX_EXPONENT = 8.0

Tensor = torch.Tensor
Compiled = Callable[[dict[str, Tensor]], Tensor]


def _softplus(x: Tensor) -> Tensor:
    return torch.nn.functional.softplus(x)


def _reduce(fn: Callable[[Tensor], Tensor]) -> Callable[[Tensor], Tensor]:
    """Reductions over the time axis; a per-plan scalar ([B]) passes through unchanged."""

    def apply(x: Tensor) -> Tensor:
        return fn(x) if x.dim() == 2 else x

    return apply


FUNCTIONS: dict[str, tuple[int, Callable[..., Tensor]]] = {
    # name: (number of arguments, implementation)
    "mean": (1, _reduce(lambda x: x.mean(dim=1))),
    "sum": (1, _reduce(lambda x: x.sum(dim=1))),
    "min": (1, _reduce(lambda x: x.min(dim=1).values)),
    "max": (1, _reduce(lambda x: x.max(dim=1).values)),
    "first": (1, _reduce(lambda x: x[:, 0])),
    "last": (1, _reduce(lambda x: x[:, -1])),
    "diff": (1, lambda x: x[:, 1:] - x[:, :-1]),
    "abs": (1, torch.abs),
    "sqrt": (1, lambda x: torch.sqrt(x.clamp(min=1e-12))),
    "exp": (1, lambda x: torch.exp(x.clamp(max=50.0))),
    "log": (1, lambda x: torch.log(x.clamp(min=1e-12))),
    "sin": (1, torch.sin),
    "cos": (1, torch.cos),
    "tanh": (1, torch.tanh),
    "softplus": (1, _softplus),
    "relu": (1, torch.relu),
    "hypot": (2, lambda a, b: torch.sqrt((a * a + b * b).clamp(min=1e-12))),
}
CONSTANTS = {"pi": math.pi, "e": math.e}


class _Compiler:
    def __init__(self, text: str, dims: tuple[str, ...]) -> None:
        self.text, self.dims = text, dims

    def fail(self, node: ast.AST, why: str) -> DogError:
        token = ast.get_source_segment(self.text, node) or type(node).__name__
        return DogError(f"goal expression {self.text!r}: {why}: {token!r}")

    def compile(self, node: ast.AST, depth: int = 0) -> Compiled:
        if depth > MAX_DEPTH:
            raise self.fail(node, "nested too deeply")
        d = depth + 1
        if isinstance(node, ast.Expression):
            return self.compile(node.body, d)
        if isinstance(node, ast.Constant):
            if isinstance(node.value, bool) or not isinstance(node.value, (int, float)):
                raise self.fail(node, "only numbers are allowed as constants")
            value = float(node.value)
            return lambda env: torch.tensor(value, device=_device(env))
        if isinstance(node, ast.Name):
            if node.id in self.dims:
                name = node.id
                return lambda env: env[name]
            if node.id in CONSTANTS:
                value = CONSTANTS[node.id]
                return lambda env: torch.tensor(value, device=_device(env))
            raise self.fail(node, f"unknown name (state dims: {', '.join(self.dims)}; constants: pi, e)")
        if isinstance(node, ast.UnaryOp) and isinstance(node.op, (ast.USub, ast.UAdd)):
            inner = self.compile(node.operand, d)
            return (lambda env: -inner(env)) if isinstance(node.op, ast.USub) else inner
        if isinstance(node, ast.BinOp):
            return self.binop(node, d)
        if isinstance(node, ast.Call):
            return self.call(node, d)
        if isinstance(node, ast.Subscript):
            return self.subscript(node, d)
        raise self.fail(node, "not allowed")

    def binop(self, node: ast.BinOp, d: int) -> Compiled:
        left = self.compile(node.left, d)
        if isinstance(node.op, ast.Pow):
            exponent = _constant_value(node.right)
            if exponent is None:
                raise self.fail(node.right, "exponents must be number constants")
            if abs(exponent) > MAX_EXPONENT:
                raise self.fail(node.right, f"exponent larger than {MAX_EXPONENT:g} in size")
            if exponent != int(exponent):
                return lambda env: left(env).clamp(min=1e-12) ** exponent
            return lambda env: left(env) ** exponent
        right = self.compile(node.right, d)
        ops: dict[type, Callable[[Tensor, Tensor], Tensor]] = {
            ast.Add: torch.add,
            ast.Sub: torch.sub,
            ast.Mult: torch.mul,
            ast.Div: lambda a, b: a / torch.where(b.abs() < 1e-12, torch.full_like(b, 1e-12), b),
        }
        for op_type, fn in ops.items():
            if isinstance(node.op, op_type):
                return lambda env: fn(left(env), right(env))
        raise self.fail(node, "operator not allowed (use + - * / **)")

    def call(self, node: ast.Call, d: int) -> Compiled:
        if not isinstance(node.func, ast.Name):
            raise self.fail(node.func, "only plain function names can be called")
        name = node.func.id
        if name not in FUNCTIONS:
            raise self.fail(node.func, f"unknown function (allowed: {', '.join(sorted(FUNCTIONS))})")
        if node.keywords:
            raise self.fail(node, "keyword arguments are not allowed")
        n_args, fn = FUNCTIONS[name]
        if len(node.args) != n_args:
            raise self.fail(node, f"{name} takes {n_args} argument{'s' if n_args > 1 else ''}")
        args = [self.compile(a, d) for a in node.args]
        return lambda env: fn(*(a(env) for a in args))

    def subscript(self, node: ast.Subscript, d: int) -> Compiled:
        value = self.compile(node.value, d)
        sl = node.slice
        if isinstance(sl, ast.Slice):
            if sl.step is not None:
                raise self.fail(sl, "slice steps are not allowed")
            bounds = []
            for b in (sl.lower, sl.upper):
                v = None if b is None else _constant_value(b)
                if b is not None and (v is None or v != int(v)):
                    raise self.fail(b, "slice bounds must be integer constants")
                bounds.append(None if v is None else int(v))
            lo, hi = bounds

            def sliced(env: dict[str, Tensor]) -> Tensor:
                x = value(env)
                if x.dim() != 2:
                    raise DogError(f"goal expression {self.text!r}: only per-step values can be sliced")
                out = x[:, lo:hi]
                if out.shape[1] == 0:
                    raise DogError(f"goal expression {self.text!r}: slice [{lo}:{hi}] is empty for {x.shape[1]} steps")
                return out

            return sliced
        v = _constant_value(sl)
        if v is None or v != int(v):
            raise self.fail(sl, "indices must be integer constants")
        index = int(v)

        def indexed(env: dict[str, Tensor]) -> Tensor:
            x = value(env)
            if x.dim() != 2:
                raise DogError(f"goal expression {self.text!r}: only per-step values can be indexed")
            if not -x.shape[1] <= index < x.shape[1]:
                raise DogError(f"goal expression {self.text!r}: index {index} is out of range for {x.shape[1]} steps")
            return x[:, index]

        return indexed


def _constant_value(node: ast.AST) -> float | None:
    """The value of a (possibly negated) number literal, else None."""
    if isinstance(node, ast.UnaryOp) and isinstance(node.op, (ast.USub, ast.UAdd)):
        inner = _constant_value(node.operand)
        return None if inner is None else (-inner if isinstance(node.op, ast.USub) else inner)
    if isinstance(node, ast.Constant) and isinstance(node.value, (int, float)) and not isinstance(node.value, bool):
        return float(node.value)
    return None


def compile_expression(text: str, dims: tuple[str, ...]) -> Callable[[Tensor], Tensor]:
    """Check `text` and return f(traj [B, H, D]) -> energies [B]."""
    if not text.strip():
        raise DogError("goal expression is empty")
    if len(text) > MAX_LENGTH:
        raise DogError(f"goal expression is longer than {MAX_LENGTH} characters")
    try:
        tree = ast.parse(text.strip(), mode="eval")
    except SyntaxError as e:
        raise DogError(f"goal expression {text!r} does not parse: {e.msg} at column {e.offset}") from None
    compiler = _Compiler(text.strip(), dims)
    body = compiler.compile(tree)
    if not any(isinstance(node, ast.Name) and node.id in dims for node in ast.walk(tree)):
        raise DogError(
            f"goal expression {text!r} names no state dim ({', '.join(dims)}): a constant cannot steer a plan"
        )

    def energy(traj: Tensor) -> Tensor:
        env = {name: traj[..., i] for i, name in enumerate(dims)}
        out = body(env)
        if out.dim() == 0:
            out = out.expand(traj.shape[0])
        if out.dim() != 1:
            raise DogError(
                f"goal expression {text!r} gives one value per plan step; reduce it to one per plan "
                "(wrap it in mean(), sum(), last(), ...)"
            )
        return out

    return energy


def _device(env: dict) -> torch.device | None:
    """The device the plan's dims are on (a constant is made there)."""
    return next(iter(env.values())).device if env else None
