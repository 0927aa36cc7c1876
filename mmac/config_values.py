"""The value layer of :mod:`mmac.config`: numbers and arithmetic strings, vectors, checked
tables, the limits on what a configuration may hold, and one error for several mistakes.

Every function names the key path it was given (``where``) in its errors, so that the
message says where in the file the mistake is.
"""

from __future__ import annotations

import ast
import math
import operator
import re
import sys
from pathlib import Path

import numpy as np

from .errors import ConfigurationError, MmacError, ShapeError, nearest

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib

# ============================================================================ limits
#: Bounds on what a configuration can hold: far above any real one, far below what
#: would exhaust the parser (Python's recursion limit, its int-string limit, memory).
MAX_FILE_BYTES = 1 << 20
MAX_DEPTH = 32
MAX_STRING = 4096
MAX_EXPRESSION = 200
_MAX_INT_BITS = 1024  # beyond this an integer is no float (about 1.8e308)


def _short(value) -> str:
    """``repr(value)``, cut to 80 characters (and safe for an integer too long to print)."""
    if isinstance(value, int) and value.bit_length() > 100:  # (repr fails beyond 4300 digits)
        try:
            return f"an integer of {len(str(abs(value)))} digits"
        except ValueError:  # beyond int's string-conversion limit (4300 digits)
            return f"an integer of about {math.floor(math.log10(abs(value))) + 1} digits"
    text = repr(value)
    return text if len(text) <= 80 else text[:77] + "..."


def check_limits(data) -> None:
    """A :class:`ConfigurationError` naming the key path of the first value that lies beyond
    the limits above: nested deeper than :data:`MAX_DEPTH`, a string longer than
    :data:`MAX_STRING`, an integer beyond the range of a float."""
    stack = [(data, "", 0)]
    while stack:
        value, where, depth = stack.pop()
        name = where or "the top level"
        if isinstance(value, (dict, list, tuple)):
            if depth > MAX_DEPTH:
                raise ConfigurationError(f"{name}: tables or arrays nested more than {MAX_DEPTH} levels deep")
            items = value.items() if isinstance(value, dict) else enumerate(value)
            for k, v in items:
                if isinstance(value, dict) and isinstance(k, str) and len(k) > MAX_STRING:
                    raise ConfigurationError(f"{name}: a key of {len(k)} characters (at most {MAX_STRING})")
                child = f"{where}[{k}]" if not isinstance(value, dict) else (f"{where}.{k}" if where else str(k))
                stack.append((v, child, depth + 1))
        elif isinstance(value, str) and len(value) > MAX_STRING:
            raise ConfigurationError(f"{name}: a string of {len(value)} characters (at most {MAX_STRING})")
        elif isinstance(value, int) and not isinstance(value, bool) and value.bit_length() > _MAX_INT_BITS:
            raise ConfigurationError(f"{name}: {_short(value)}, beyond the range of a float (about 1.8e308)")


def _line_of(text: str, pos: int) -> str:
    return f"at line {text.count(chr(10), 0, pos) + 1} "


def deepest_line(text: str) -> str:
    """Where brackets nest deepest in ``text`` (strings and comments not told apart: for a message)."""
    depth = best = pos = 0
    for i, ch in enumerate(text):
        if ch in "[{":
            depth += 1
            if depth > best:
                best, pos = depth, i
        elif ch in "]}":
            depth -= 1
    return _line_of(text, pos) if best else ""


def longest_number(text: str) -> str:
    """The key and line of the longest run of digits in ``text`` (for a message), if long."""
    runs = list(re.finditer(r"\d[\d_]{399,}", text))
    if not runs:
        return ""
    m = max(runs, key=lambda r: len(r.group()))
    line_start = text.rfind("\n", 0, m.start()) + 1
    key = re.match(r"\s*([A-Za-z0-9_.\"'-]+)\s*=", text[line_start:m.start()])
    return (f"{'key ' + repr(key.group(1)) + ' ' if key else ''}{_line_of(text, m.start())}holds a number of "
            f"{len(m.group())} digits, more than any value needs")


def read_toml(path: Path, what: str) -> dict:
    """The tables of the TOML file at ``path`` (a ``what`` file: "config", "sweep"), within the
    limits above; a :class:`ConfigurationError` names the file and what is wrong with it."""
    if not path.is_file():
        if path.is_dir():
            raise ConfigurationError(f"{path}: a folder, not a {what} file (give the .toml file in it)")
        raise ConfigurationError(f"{path}: no such {what} file")
    try:
        size = path.stat().st_size
        if size > MAX_FILE_BYTES:
            raise ConfigurationError(f"{path}: the {what} file has {size} bytes, more than a configuration needs "
                                     f"(at most {MAX_FILE_BYTES}); is it the right file?")
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise ConfigurationError(f"{path}: cannot read the {what} file ({exc.strerror or exc})") from exc
    except UnicodeDecodeError as exc:
        raise ConfigurationError(f"{path}: not valid TOML: {exc}") from exc
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigurationError(f"{path}: not valid TOML: {exc}") from exc
    except RecursionError:  # tomllib parses nested inline tables and arrays recursively
        raise ConfigurationError(f"{path}: not valid TOML: inline tables or arrays nested too deeply "
                                 f"{deepest_line(text)}(a configuration needs at most {MAX_DEPTH} levels)") from None
    except (ValueError, MemoryError) as exc:  # e.g. an integer of more than 4300 digits (int's own limit)
        digits = longest_number(text)
        raise ConfigurationError(f"{path}: not valid TOML: " + (digits or f"{type(exc).__name__}: {exc}")) from None


# ============================================================================ values
_OPS = {ast.Add: operator.add, ast.Sub: operator.sub, ast.Mult: operator.mul, ast.Div: operator.truediv,
        ast.Pow: operator.pow, ast.USub: operator.neg, ast.UAdd: operator.pos}


def _eval(node):
    if isinstance(node, ast.Expression):
        return _eval(node.body)
    if isinstance(node, ast.Constant) and isinstance(node.value, (int, float)) and not isinstance(node.value, bool):
        return float(node.value)
    if isinstance(node, ast.Name) and node.id == "pi":
        return math.pi
    if isinstance(node, ast.BinOp) and type(node.op) in _OPS:
        return _OPS[type(node.op)](_eval(node.left), _eval(node.right))
    if isinstance(node, ast.UnaryOp) and type(node.op) in _OPS:
        return _OPS[type(node.op)](_eval(node.operand))
    raise ValueError("not an arithmetic expression in numbers and pi")


def number(value, where: str) -> float:
    """A TOML number, or an arithmetic string in ``pi``."""
    if isinstance(value, bool):
        raise ConfigurationError(f"{where}: expected a number, got {value!r}")
    if isinstance(value, (int, float)):
        try:
            x = float(value)
        except OverflowError:
            raise ConfigurationError(f"{where}: expected a finite number, got {_short(value)} (beyond the range "
                                     "of a float, about 1.8e308)") from None
    elif isinstance(value, str):
        if len(value) > MAX_EXPRESSION:
            raise ConfigurationError(f"{where}: expected a number or a short expression such as \"pi/3\", got a string "
                                     f"of {len(value)} characters (at most {MAX_EXPRESSION}): {_short(value)}")
        try:
            x = float(_eval(ast.parse(value, mode="eval")))
        except (SyntaxError, ValueError, ZeroDivisionError, OverflowError, RecursionError, MemoryError) as exc:
            raise ConfigurationError(f"{where}: expected a number or an expression such as \"pi/3\", "
                                     f"got {_short(value)}") from exc
    else:
        raise ConfigurationError(f"{where}: expected a number, got {type(value).__name__} {_short(value)}")
    if not math.isfinite(x):
        raise ConfigurationError(f"{where}: expected a finite number, got {_short(value)}")
    return x


def _shape_of(value) -> str:
    if isinstance(value, list):
        if value and all(isinstance(v, list) for v in value):
            inner = {len(v) for v in value}
            return f"({len(value)}, {inner.pop()})" if len(inner) == 1 else f"{len(value)} rows of lengths {sorted(inner)}"
        return f"({len(value)},)"
    return "a scalar" if isinstance(value, (int, float, str)) else type(value).__name__


def vector(value, n: int, where: str, *, names=None, broadcast: bool = False) -> np.ndarray:
    """``n`` numbers from a list (or one number when ``broadcast`` or n = 1)."""
    if not isinstance(value, list):
        if broadcast or n == 1:
            return np.full(n, number(value, where))
        raise ShapeError(f"{where}: expected a list of {n} numbers{_named(names)}, got {_shape_of(value)} {value!r}")
    if len(value) != n or any(isinstance(v, (list, dict)) for v in value):
        raise ShapeError(f"{where}: expected shape ({n},){_named(names)}, got shape {_shape_of(value)}")
    return np.array([number(v, f"{where}[{k}]") for k, v in enumerate(value)])


def _named(names) -> str:
    if not names:
        return ""
    names = list(names)
    return f" ({', '.join(names[:6])}{', ...' if len(names) > 6 else ''})"


class Table:
    """A TOML table at ``path``, its keys checked against ``allowed`` up front."""

    def __init__(self, data, path: str, allowed, *, context: str | None = None, sink: list | None = None):
        """``sink``: a list that collects the unknown-key errors (else they are raised, all at once)."""
        if not isinstance(data, dict):
            raise ConfigurationError(f"{path or 'the file'}: expected a table, got {type(data).__name__} {_short(data)}")
        self.data, self.path = data, path
        unknown = [
            ConfigurationError(f"unknown key '{f'{path}.{key}' if path else key}'{nearest(key, allowed)}; valid keys in "
                               f"{context or path or 'the top level'}: {', '.join(allowed)}")
            for key in data if key not in allowed]
        if sink is not None:
            sink.extend(unknown)
        elif unknown:
            raise combined(unknown)

    def where(self, key: str) -> str:
        return f"{self.path}.{key}" if self.path else key

    def has(self, key: str) -> bool:
        return key in self.data

    def get(self, key: str, default=None):
        return self.data.get(key, default)

    def require(self, key: str, what: str = ""):
        if key not in self.data:
            raise ConfigurationError(f"missing required key '{self.where(key)}'{': ' + what if what else ''}")
        return self.data[key]

    def table(self, key: str, allowed, *, required: bool = False, sink: list | None = None) -> Table:
        if key not in self.data and not required:
            return Table({}, self.where(key), allowed)
        return Table(self.require(key), self.where(key), allowed, sink=sink)

    def number(self, key: str, default=None, *, positive: bool = False, nonnegative: bool = False) -> float:
        if key not in self.data:
            if default is None:
                self.require(key)
            return default
        x = number(self.data[key], self.where(key))
        if positive and not x > 0:
            raise ConfigurationError(f"{self.where(key)}: expected a number > 0, got {x:g}")
        if nonnegative and not x >= 0:
            raise ConfigurationError(f"{self.where(key)}: expected a number ≥ 0, got {x:g}")
        return x

    def string(self, key: str, choices=None, default=None) -> str:
        value = self.data.get(key, default)
        if value is None:
            self.require(key)
        if not isinstance(value, str):
            raise ConfigurationError(f"{self.where(key)}: expected a string, got {type(value).__name__} {value!r}")
        if choices is not None and value not in choices:
            raise ConfigurationError(f"{self.where(key)}: unknown value {value!r}{nearest(value, choices)}; "
                                     f"valid: {', '.join(choices)}")
        return value

    def strings(self, key: str) -> tuple[str, ...]:
        value = self.data.get(key, [])
        if isinstance(value, str) or not isinstance(value, list) or not all(isinstance(v, str) for v in value):
            raise ConfigurationError(f"{self.where(key)}: expected a list of strings, got {value!r}")
        return tuple(value)



def combined(errors) -> MmacError:
    """One error for the mistakes ``errors`` (each message names its key path): the first
    one's message, then the others, numbered; the first one's type when they all share it."""
    unique = list({str(e): e for e in errors}.values())
    first = unique[0]
    if len(unique) == 1:
        return first
    kinds = {type(e) for e in unique}
    kind = kinds.pop() if len(kinds) == 1 else (
        ConfigurationError if all(isinstance(e, ConfigurationError) for e in unique) else MmacError)
    more = "; ".join(f"({k}) {e}" for k, e in enumerate(unique[1:], start=2))
    try:
        out = kind(f"{first}; and {len(unique) - 1} more mistake(s): {more}")
    except TypeError:
        out = ConfigurationError(f"{first}; and {len(unique) - 1} more mistake(s): {more}")
    out.mistakes = unique
    return out
