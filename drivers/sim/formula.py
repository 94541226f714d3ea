"""The height of an analytic ground: a safe formula `z(x, y)` plus seeded smooth noise.

A scene file is untrusted input, so its formula is never handed to `eval`. It is parsed with
`ast`, checked against a short list of node types, names and numpy functions, capped in size
(`MAX_CHARS` characters, `MAX_NODES` nodes), and evaluated by walking the tree with every number
as a float64: there is no integer arithmetic, so `(9**9)**(9**9)` is `inf` at once instead of an
hour of big-integer power, and the cost of one evaluation is at most `MAX_NODES` vectorised numpy
operations over the points asked for. A formula whose value over the ground's extent is not
finite (`1/0`, an overflowing power, `log` of a negative number) is refused when the scene is
loaded, with the file and the key.
"""

from __future__ import annotations

import ast
import math
from collections.abc import Callable
from typing import Any

import numpy as np

from workbench.schema import ConfigValueError

__all__ = ["FUNCTIONS", "MAX_CHARS", "MAX_NODES", "Formula", "HeightField"]

#: the numpy functions a formula may call
FUNCTIONS: dict[str, Callable[..., Any]] = {
    name: getattr(np, name)
    for name in (
        "sin", "cos", "tan", "arctan", "arctan2", "exp", "log", "sqrt", "abs", "tanh",
        "hypot", "minimum", "maximum", "where", "clip", "floor", "round",
    )
}  # fmt: skip
_CONSTS = {"pi": math.pi, "e": math.e}
#: a formula longer than this many characters, or with more AST nodes, is refused
MAX_CHARS = 2000
MAX_NODES = 400
_BINARY = {
    ast.Add: np.add,
    ast.Sub: np.subtract,
    ast.Mult: np.multiply,
    ast.Div: np.true_divide,
    ast.Pow: np.power,
    ast.Mod: np.remainder,
    ast.FloorDiv: np.floor_divide,
}
_UNARY = {ast.USub: np.negative, ast.UAdd: np.positive}
_COMPARE = {ast.Lt: np.less, ast.Gt: np.greater, ast.LtE: np.less_equal, ast.GtE: np.greater_equal}
_NODES = (
    ast.Expression, ast.BinOp, ast.UnaryOp, ast.Call, ast.Name, ast.Load, ast.Constant,
    ast.Compare, *_BINARY, *_UNARY, *_COMPARE,
)  # fmt: skip


class Formula:
    """`z(x, y)` from a numpy expression such as `0.05*sin(x) + 0.02*cos(2*y)` (metres).

    Raises `ConfigValueError("formula", ...)` on anything but numbers, `x`, `y`, `pi`, `e`,
    `FUNCTIONS` calls, arithmetic (+ - * / // % **) and comparisons.
    """

    def __init__(self, text: str) -> None:
        if len(text) > MAX_CHARS:
            raise ConfigValueError(
                "formula", f"too long: {len(text)} characters (at most {MAX_CHARS})"
            )
        try:
            tree = ast.parse(text, mode="eval")
        except SyntaxError as err:
            raise ConfigValueError("formula", f"not an expression: {text!r} ({err.msg})") from err
        except (RecursionError, MemoryError) as err:
            raise ConfigValueError("formula", "nested too deeply") from err
        n_nodes = 0
        for node in ast.walk(tree):
            n_nodes += 1
            if n_nodes > MAX_NODES:
                raise ConfigValueError(
                    "formula", f"too large: more than {MAX_NODES} terms and operators"
                )
            if not isinstance(node, _NODES):
                raise ConfigValueError(
                    "formula", f"{type(node).__name__} is not allowed in {text!r}"
                )
            if isinstance(node, ast.Name) and node.id not in {"x", "y", *FUNCTIONS, *_CONSTS}:
                allowed = ", ".join(["x", "y", *_CONSTS, *FUNCTIONS])
                raise ConfigValueError(
                    "formula", f"unknown name {node.id!r} in {text!r} (allowed: {allowed})"
                )
            if isinstance(node, ast.Constant) and not isinstance(node.value, int | float):
                raise ConfigValueError("formula", f"only numbers are allowed, got {node.value!r}")
            if isinstance(node, ast.Call) and not (
                isinstance(node.func, ast.Name) and node.func.id in FUNCTIONS
            ):
                raise ConfigValueError(
                    "formula", f"only {', '.join(FUNCTIONS)} can be called, in {text!r}"
                )
        self.text = text
        self._tree = tree.body
        self._check_values(self._tree)

    def _check_values(self, node: ast.AST) -> None:
        """A function is only called, never used as a value (`sin + 1`)."""
        if isinstance(node, ast.Name) and node.id in FUNCTIONS:
            raise ConfigValueError(
                "formula", f"{node.id} is a function: call it, {node.id}(...), in {self.text!r}"
            )
        if isinstance(node, ast.Call):
            children = node.args
        else:
            children = list(ast.iter_child_nodes(node))
        for child in children:
            self._check_values(child)

    def _eval(self, node: ast.AST, env: dict[str, Any]) -> Any:
        if isinstance(node, ast.Constant):
            return np.float64(node.value)
        if isinstance(node, ast.Name):
            return env[node.id]
        if isinstance(node, ast.BinOp):
            return _BINARY[type(node.op)](self._eval(node.left, env), self._eval(node.right, env))
        if isinstance(node, ast.UnaryOp):
            return _UNARY[type(node.op)](self._eval(node.operand, env))
        if isinstance(node, ast.Compare):
            left = self._eval(node.left, env)
            out = None
            for op, comp in zip(node.ops, node.comparators, strict=True):
                right = self._eval(comp, env)
                term = _COMPARE[type(op)](left, right)
                out = term if out is None else np.logical_and(out, term)
                left = right
            return out
        if isinstance(node, ast.Call):
            return FUNCTIONS[node.func.id](*(self._eval(a, env) for a in node.args))
        msg = f"formula: cannot evaluate {type(node).__name__}"  # excluded in __init__
        raise TypeError(msg)

    def __call__(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """z at (x, y): float64 of their broadcast shape (non-finite where the formula is)."""
        env = {"x": x, "y": y, **_CONSTS}
        with np.errstate(all="ignore"):
            z = self._eval(self._tree, env)
        return np.broadcast_to(np.asarray(z, dtype=np.float64), np.broadcast(x, y).shape)

    def check(self, extent: tuple[float, float, float, float], n: int = 33) -> None:
        """Evaluate on an n × n grid over `extent` (corners included): a `ConfigValueError`
        naming the first point where the value is not finite, or the evaluation's own error."""
        x0, x1, y0, y1 = extent
        gx, gy = np.meshgrid(np.linspace(x0, x1, n), np.linspace(y0, y1, n), indexing="ij")
        try:
            z = self(gx, gy)
        except (TypeError, ValueError, ArithmeticError) as err:
            raise ConfigValueError(
                "formula", f"cannot be evaluated: {self.text!r} ({err})"
            ) from err
        bad = ~np.isfinite(z)
        if bad.any():
            i = np.flatnonzero(bad.ravel())[0]
            raise ConfigValueError(
                "formula",
                f"{self.text!r} is not finite at x = {gx.ravel()[i]:g}, y = {gy.ravel()[i]:g} "
                f"(got {float(z.ravel()[i])!r}): a division by zero, an overflowing power or a "
                "function outside its domain",
            )


class HeightField:
    """The intact ground of a plane or height-field `GroundConfig`: `height` + the formula +
    smooth Gaussian noise (`noise_amplitude_m`, `noise_scale_m`, `noise_seed`), at any (x, y)."""

    def __init__(self, ground: Any) -> None:  # drivers.sim.spec.GroundConfig
        self.ground = ground
        self.formula = Formula(ground.formula) if ground.formula else None
        self._noise: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None

    def noise_field(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(xs, ys, values): the seeded noise on its grid (a quarter of the correlation length)."""
        if self._noise is None:
            from scipy.ndimage import gaussian_filter

            g = self.ground
            step = g.noise_scale_m / 4.0
            x0, x1, y0, y1 = g.extent
            pad = 4 * g.noise_scale_m
            xs = np.arange(x0 - pad, x1 + pad + step, step)
            ys = np.arange(y0 - pad, y1 + pad + step, step)
            white = np.random.default_rng(g.noise_seed).standard_normal((xs.size, ys.size))
            smooth = gaussian_filter(white, sigma=2.0, mode="wrap")
            smooth *= g.noise_amplitude_m / smooth.std()
            self._noise = (xs, ys, smooth)
        return self._noise

    def __call__(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Metres, the broadcast shape of x and y."""
        g = self.ground
        z = np.full(np.broadcast(x, y).shape, g.height)
        if self.formula is not None:
            z = z + self.formula(x, y)
        if g.noise_amplitude_m > 0:
            from scipy.ndimage import map_coordinates

            xs, ys, field_ = self.noise_field()
            step = xs[1] - xs[0]
            coords = np.stack([(x - xs[0]) / step, (y - ys[0]) / step]).reshape(2, -1)
            z = z + map_coordinates(field_, coords, order=1, mode="nearest").reshape(z.shape)
        return z
