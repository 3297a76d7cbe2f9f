"""Reading YAML mappings field by field: unknown fields and bad values become ScenarioError
naming the file and the field path (``vehicles[1].lidar.channels``)."""

from __future__ import annotations

import math
from dataclasses import MISSING, fields
from typing import Any, Callable


class ScenarioError(ValueError):
    """A scenario file is invalid: ``source: field: problem``."""

    def __init__(self, source: str, field_path: str, problem: str) -> None:
        super().__init__(f"{source}: {field_path or '<top>'}: {problem}")
        self.source, self.field_path, self.problem = source, field_path, problem


class Obj:
    """A mapping being read: remembers which keys were used, so unknown ones are errors."""

    def __init__(self, data: Any, path: str, src: str) -> None:
        if not isinstance(data, dict):
            raise ScenarioError(src, path, f"expected a mapping, got {type(data).__name__}")
        self.d, self.path, self.src, self.used = data, path, src, set()

    def fail(self, key: str, problem: str) -> ScenarioError:
        return ScenarioError(self.src, f"{self.path}.{key}" if self.path else key, problem)

    def get(self, key: str, conv: Callable[[Any, str], Any], default: Any = ..., ) -> Any:
        self.used.add(key)
        if key not in self.d or (self.d[key] is None and default is None):
            if default is ...:
                raise self.fail(key, "required field is missing")
            return default
        try:
            return conv(self.d[key], f"{self.path}.{key}" if self.path else key)
        except ScenarioError:
            raise
        except (TypeError, ValueError) as e:
            raise self.fail(key, str(e)) from None

    def done(self) -> None:
        extra = sorted(set(map(str, self.d)) - self.used)
        if extra:
            raise self.fail(extra[0], f"unknown field (allowed: {', '.join(sorted(self.used))})")


def num(v: Any, _p: str = "") -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise ValueError(f"expected a finite number, got {v!r}")
    return float(v)


def integer(v: Any, _p: str = "") -> int:
    if isinstance(v, bool) or not isinstance(v, int):
        raise ValueError(f"expected an integer, got {v!r}")
    return v


def string(v: Any, _p: str = "") -> str:
    if not isinstance(v, str) or not v:
        raise ValueError(f"expected a non-empty string, got {v!r}")
    return v


def vec(n: int) -> Callable[[Any, str], tuple]:
    def conv(v: Any, _p: str = "") -> tuple:
        if not isinstance(v, (list, tuple)) or len(v) != n:
            raise ValueError(f"expected a list of {n} numbers, got {v!r}")
        return tuple(num(x) for x in v)
    return conv


def choice(options: tuple[str, ...]) -> Callable[[Any, str], str]:
    def conv(v: Any, _p: str = "") -> str:
        if v not in options:
            raise ValueError(f"expected one of {', '.join(options)}, got {v!r}")
        return v
    return conv


def positive(lo: float = 0.0, hi: float = math.inf, strict: bool = True) -> Callable[[Any, str], float]:
    def conv(v: Any, _p: str = "") -> float:
        x = num(v)
        if (x <= lo if strict else x < lo) or x > hi:
            raise ValueError(f"expected a number in {'(' if strict else '['}{lo}, {hi}], got {x}")
        return x
    return conv


def dataclass_from(cls: type, o: Obj, convs: dict[str, Callable]) -> Any:
    kwargs = {}
    for f in fields(cls):
        if f.name in convs:
            kwargs[f.name] = o.get(f.name, convs[f.name], ... if f.default is MISSING else f.default)
    o.done()
    try:
        return cls(**kwargs)
    except (TypeError, ValueError) as e:
        raise ScenarioError(o.src, o.path, str(e)) from None


def raise_(e: Exception) -> Any:
    raise e
