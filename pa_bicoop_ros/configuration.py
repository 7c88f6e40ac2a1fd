"""Validated reading of YAML configuration: every error names the file and the key path.

The configurations (the cell, the model, training, the safety limits) are pydantic schema classes
derived from `ConfigSchema`: unknown keys are refused (a misspelt limit must never be silently
ignored on a robot), ranges are declared on the fields, and `validated` turns pydantic's
ValidationError into one `ConfigError` "file: key: what is wrong". Checks that relate several keys
raise `key_error`, which names the key they blame.
"""

from __future__ import annotations

import functools
import re
from pathlib import Path
from typing import Annotated, Any, TypeVar

import yaml
from pydantic import AllowInfNan, BaseModel, BeforeValidator, ConfigDict, Field, Strict, StrictInt, TypeAdapter
from pydantic import ValidationError
from pydantic_core import PydanticCustomError

from pa_bicoop_ros.errors import InputError

Schema = TypeVar("Schema")
_UNKNOWN_KEY = ("extra_forbidden", "unexpected_keyword_argument")  # of a model, of a dataclass

# Field types. Numbers are strict: YAML's "0.5" (a string) or `true` is not a number.
Number = Annotated[float, Strict(), AllowInfNan(False)]
Positive = Annotated[Number, Field(gt=0)]
NonNegative = Annotated[Number, Field(ge=0)]
Integer = StrictInt
Name = Annotated[str, Strict(), Field(min_length=1)]


class ConfigError(InputError):
    """A configuration value is missing, malformed or out of range."""

    def __init__(self, source: str, key: str, message: str) -> None:
        self.source = source
        self.key = key
        location = f"{source}: {key}" if key else source
        super().__init__(f"{location}: {message}")


class ConfigSchema(BaseModel):
    """A section of a configuration file: unknown keys refused, immutable once validated."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    def changed(self: Schema, source: str = "a changed configuration", **changes: Any) -> Schema:
        """A copy with some keys changed (a mapping changes a section key by key), validated anew."""
        return validated(type(self), merged(self.model_dump(), changes), source)


def key_error(message: str, key: str | None = None) -> PydanticCustomError:
    """An error of a check across keys, blaming `key` inside the section checked (None: the section)."""
    return PydanticCustomError("config", "{message}", {"message": message, "key": key})


def vector(length: int, item: Any = Number) -> Any:
    """The type of a list of `length` finite numbers (each an `item`), as a tuple."""

    def check_length(value: Any) -> Any:
        if not isinstance(value, (list, tuple)) or len(value) != length:
            raise key_error(f"expected a list of {length} numbers, got {_describe(value)}")
        return value

    return Annotated[tuple[item, ...], BeforeValidator(check_length)]


def read_yaml(file: str | Path) -> Any:
    """A YAML file's content; a ConfigError naming the file if it is unreadable, not YAML or empty."""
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
    return data


def load_config(schema: type[Schema], file: str | Path, context: dict[str, Any] | None = None) -> Schema:
    """A YAML file validated by `schema`."""
    return validated(schema, read_yaml(file), str(file), context)


def validated(schema: type[Schema], data: Any, source: str, context: dict[str, Any] | None = None) -> Schema:
    """`data` validated by `schema` (a ConfigSchema, or a dataclass whose `__pydantic_config__` forbids
    extra keys); the first problem as a ConfigError naming `source` and the key."""
    try:
        return _adapter(schema).validate_python(data, context=context)
    except ValidationError as error:
        raise config_error(error, source) from None


@functools.cache
def _adapter(schema: type) -> TypeAdapter:
    return TypeAdapter(schema)


def config_error(error: ValidationError, source: str) -> ConfigError:
    """Pydantic's first error in the project's words; unknown keys of one section are named together."""
    errors = error.errors(include_url=False)
    first = errors[0]
    location = [str(part) for part in first["loc"] if part != "[key]"]  # a mapping's bad key: named as the key
    if first["type"] in _UNKNOWN_KEY:
        parent = first["loc"][:-1]
        unknown = sorted(str(e["loc"][-1]) for e in errors if e["type"] in _UNKNOWN_KEY and e["loc"][:-1] == parent)
        return ConfigError(source, ".".join(location[:-1]), f"unknown key(s): {', '.join(unknown)}")
    context = first.get("ctx", {})
    if first["type"] == "config" and context.get("key"):
        location.append(context["key"])
    return ConfigError(source, ".".join(location), _message(first["type"], first["input"], context, first["msg"]))


def _message(kind: str, value: Any, context: dict[str, Any], fallback: str) -> str:
    if kind == "missing":
        return "required key is missing"
    if kind == "config":
        return context["message"]
    if kind == "value_error":
        return str(context["error"])
    if kind in ("float_type", "float_parsing", "finite_number"):
        return f"expected a finite number, got {_describe(value)}"
    if kind in ("int_type", "int_parsing", "int_from_float"):
        return f"expected an integer, got {_describe(value)}"
    if kind in ("bool_type", "bool_parsing"):
        return f"expected true or false, got {value!r}"
    if kind in ("string_type", "string_too_short"):
        return f"expected a non-empty string, got {_describe(value)}"
    if kind == "literal_error":
        options = re.findall(r"'([^']*)'", context["expected"]) or [context["expected"]]
        return f"expected one of {', '.join(options)}, got {value!r}"
    if kind in ("model_type", "model_attributes_type", "dict_type", "dataclass_type"):
        return f"expected a mapping, got {_describe(value)}"
    if kind in ("tuple_type", "list_type"):
        return f"expected a list, got {_describe(value)}"
    if kind == "greater_than":
        bound = context["gt"]
        return f"must be positive, got {value:g}" if bound == 0 else f"must be > {bound:g}, got {value:g}"
    if kind == "greater_than_equal":
        return f"must be >= {context['ge']:g}, got {value:g}"
    if kind == "less_than":
        return f"must be < {context['lt']:g}, got {value:g}"
    if kind == "less_than_equal":
        return f"must be <= {context['le']:g}, got {value:g}"
    return fallback


def merged(data: dict[str, Any], changes: dict[str, Any]) -> dict[str, Any]:
    """`data` with `changes` laid over it, a section (a mapping in both) key by key."""
    result = dict(data)
    for key, value in changes.items():
        section = isinstance(value, dict) and isinstance(data.get(key), dict)
        result[key] = merged(data[key], value) if section else value
    return result


def _describe(value: Any) -> str:
    if value is None:
        return "nothing"
    if isinstance(value, (list, tuple)):
        return f"a list of {len(value)}"
    if isinstance(value, dict):
        return "a mapping"
    return f"{type(value).__name__} {value!r}"
