"""Validated reading of YAML configuration: every error names the file and the key path.

Configuration files (the cell, node parameters, model and training configs) are read through
`ConfigNode`, which records which keys were read so that `finish()` can refuse unknown keys: a
misspelt limit must never be silently ignored on a robot.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Iterator, Sequence

import numpy as np
import yaml

from pa_bicoop_ros.errors import InputError

_MISSING = object()


class ConfigError(InputError):
    """A configuration value is missing, malformed or out of range."""

    def __init__(self, source: str, key: str, message: str) -> None:
        self.source = source
        self.key = key
        location = f"{source}: {key}" if key else source
        super().__init__(f"{location}: {message}")


class ConfigNode:
    """One YAML mapping, its file and its key path inside that file."""

    def __init__(self, data: Any, source: str, path: str = "") -> None:
        if not isinstance(data, dict):
            raise ConfigError(source, path, f"expected a mapping, got {_describe(data)}")
        self._data = data
        self.source = source
        self.path = path
        self._read: set[str] = set()

    @classmethod
    def from_file(cls, file: str | Path) -> "ConfigNode":
        file = Path(file)
        try:
            text = file.read_text()
        except OSError as error:
            raise ConfigError(str(file), "", f"cannot read: {error.strerror or error}") from None
        try:
            data = yaml.safe_load(text)
        except yaml.YAMLError as error:
            mark = getattr(error, "problem_mark", None)
            where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
            problem = getattr(error, "problem", None) or str(error)
            raise ConfigError(str(file), "", f"not valid YAML{where}: {problem}") from None
        if data is None:
            raise ConfigError(str(file), "", "the file is empty")
        return cls(data, str(file))

    def key_path(self, key: str) -> str:
        return f"{self.path}.{key}" if self.path else key

    def error(self, key: str, message: str) -> ConfigError:
        return ConfigError(self.source, self.key_path(key), message)

    def keys(self) -> Iterator[str]:
        return iter(self._data)

    def has(self, key: str) -> bool:
        return key in self._data

    def raw(self, key: str, default: Any = _MISSING) -> Any:
        if key not in self._data:
            if default is _MISSING:
                raise self.error(key, "required key is missing")
            return default
        self._read.add(key)
        return self._data[key]

    def child(self, key: str) -> "ConfigNode":
        return ConfigNode(self.raw(key), self.source, self.key_path(key))

    def children(self) -> Iterator[tuple[str, "ConfigNode"]]:
        """Every entry of this mapping as a child node, in file order."""
        for key in list(self._data):
            yield str(key), self.child(key)

    def string(self, key: str, default: Any = _MISSING) -> str:
        value = self.raw(key, default)
        if not isinstance(value, str) or not value:
            raise self.error(key, f"expected a non-empty string, got {_describe(value)}")
        return value

    def choice(self, key: str, options: Sequence[str], default: Any = _MISSING) -> str:
        value = self.string(key, default)
        if value not in options:
            raise self.error(key, f"expected one of {', '.join(options)}, got {value!r}")
        return value

    def number(
        self,
        key: str,
        default: Any = _MISSING,
        *,
        minimum: float | None = None,
        maximum: float | None = None,
        positive: bool = False,
    ) -> float:
        value = self.raw(key, default)
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise self.error(key, f"expected a finite number, got {_describe(value)}")
        value = float(value)
        if positive and value <= 0:
            raise self.error(key, f"must be positive, got {value:g}")
        if minimum is not None and value < minimum:
            raise self.error(key, f"must be >= {minimum:g}, got {value:g}")
        if maximum is not None and value > maximum:
            raise self.error(key, f"must be <= {maximum:g}, got {value:g}")
        return value

    def integer(self, key: str, default: Any = _MISSING, *, minimum: int | None = None) -> int:
        value = self.raw(key, default)
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.error(key, f"expected an integer, got {_describe(value)}")
        if minimum is not None and value < minimum:
            raise self.error(key, f"must be >= {minimum}, got {value}")
        return value

    def vector(self, key: str, length: int, default: Any = _MISSING) -> np.ndarray:
        value = self.raw(key, default)
        if not isinstance(value, (list, tuple)) or len(value) != length:
            raise self.error(key, f"expected a list of {length} numbers, got {_describe(value)}")
        if not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value):
            raise self.error(key, f"expected a list of {length} numbers, got {value!r}")
        array = np.asarray(value, dtype=np.float64)
        if not np.all(np.isfinite(array)):
            raise self.error(key, f"values must be finite, got {value!r}")
        return array

    def finish(self) -> None:
        """Refuse keys that were never read: they are typos or settings this version ignores."""
        unknown = [str(k) for k in self._data if k not in self._read]
        if unknown:
            raise ConfigError(
                self.source, self.path, f"unknown key(s): {', '.join(sorted(unknown))}"
            )


def _describe(value: Any) -> str:
    if value is None:
        return "nothing"
    if isinstance(value, (list, tuple)):
        return f"a list of {len(value)}"
    if isinstance(value, dict):
        return "a mapping"
    return f"{type(value).__name__} {value!r}"
