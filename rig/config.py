"""Strict configuration files: YAML read safely, converted to msgspec structs, key-path errors.

    data = read_yaml(Path("profiles/x.yaml"), "profile")       # a mapping, or ProfileError
    prof = convert(data, Profile, "profiles/x.yaml")            # typed, bounded, or ProfileError
    # profiles/x.yaml: nodes.companion.ts_s: expected a number >= 0.005 and <= 1, got "fast"

What a file may be: a regular file (a directory or a FIFO is refused before it is opened),
UTF-8 text, YAML without duplicate keys, nested at most `MAX_DEPTH` levels, with a mapping
at the top. The schemas themselves are msgspec structs (`forbid_unknown_fields=True`, bounds
in `Annotated[..., Meta(...)]`); `convert` turns msgspec's error into one line that names
the key path, what was expected (read from the schema, every bound) and what was given.
"""

from __future__ import annotations

import functools
import re
import stat
import typing
from pathlib import Path
from typing import Any, TypeVar

import msgspec
import yaml

from rig.errors import ProfileError

MAX_DEPTH = 32
"""Deepest nesting a configuration file may have (the schemas need 5)."""

MAX_BYTES = 4 * 1024 * 1024
"""Largest configuration file read (a profile is a few KiB)."""

T = TypeVar("T")


class _NoDuplicates:
    """Mixin for a SafeLoader: a key given twice in one mapping is an error, not "last wins"."""

    def construct_mapping(self, node: Any, deep: bool = False) -> Any:
        if isinstance(node, yaml.MappingNode):
            seen: set[Any] = set()
            for key_node, _ in node.value:
                if key_node.tag == "tag:yaml.org,2002:merge":
                    continue
                key = self.construct_object(key_node, deep=True)
                if isinstance(key, (dict, list)):
                    continue  # SafeConstructor reports an unhashable key itself
                if key in seen:
                    raise yaml.constructor.ConstructorError(
                        None, None, f"duplicate key {key!r}", key_node.start_mark)
                seen.add(key)
        return super().construct_mapping(node, deep=deep)  # type: ignore[misc]  # PyYAML's loaders are untyped


class _StrictLoader(_NoDuplicates, yaml.SafeLoader):
    """SafeLoader that refuses duplicate keys and nesting deeper than MAX_DEPTH (counted as it
    composes, so a deep text fails at its first level too many: no recursion limit reached)."""

    _depth = 0

    def compose_node(self, parent: Any, index: Any) -> Any:
        self._depth += 1
        try:
            if self._depth > MAX_DEPTH:
                mark = self.peek_event().start_mark
                raise yaml.composer.ComposerError(
                    None, None, f"nested deeper than {MAX_DEPTH} levels", mark)
            return super().compose_node(parent, index)
        finally:
            self._depth -= 1


class _StrictCLoader(_NoDuplicates, yaml.CSafeLoader if yaml.__with_libyaml__ else yaml.SafeLoader):  # type: ignore[misc]  # PyYAML's loaders are untyped
    """The same rules on libyaml's parser (10x faster), for texts short enough that its
    recursive composer cannot overflow the C stack (C_MAX_CHARS); depth is checked on the
    composed node graph before anything is constructed."""

    def construct_document(self, node: Any) -> Any:
        deep = _deeper_than(node, MAX_DEPTH)
        if deep is not None:
            raise yaml.composer.ComposerError(None, None, f"nested deeper than {MAX_DEPTH} levels",
                                              deep.start_mark)
        return super().construct_document(node)


C_MAX_CHARS = 4096
"""Texts up to this long go to libyaml (nesting at most 4096 deep: far from its C stack's
limit, which a 100,000-deep text overflows); longer ones to the pure-Python parser."""


def _deeper_than(root: Any, limit: int) -> Any:
    """The first node nested deeper than `limit` (root = 1), or None; aliases visited once."""
    seen: set[int] = set()
    stack = [(root, 1)]
    while stack:
        node, depth = stack.pop()
        if id(node) in seen:
            continue
        seen.add(id(node))
        if depth > limit:
            return node
        if isinstance(node, yaml.SequenceNode):
            stack.extend((child, depth + 1) for child in node.value)
        elif isinstance(node, yaml.MappingNode):
            stack.extend((child, depth + 1) for pair in node.value for child in pair)
    return None


# YAML 1.2 numbers PyYAML (YAML 1.1) reads as text: 1e-3, 1E6, 2.5e300 (no dot or no sign).
for _loader in (_StrictLoader, _StrictCLoader):
    _loader.add_implicit_resolver(
        "tag:yaml.org,2002:float",
        re.compile(r"^[-+]?(?:[0-9][0-9_]*(?:\.[0-9_]*)?|\.[0-9_]+)[eE][-+]?[0-9]+$"),
        list("-+0123456789."))


def describe(value: Any) -> str:
    """What was given, short, for an error message."""
    if isinstance(value, str):
        return f'"{value[:60]}{"..." if len(value) > 60 else ""}"'.replace("\x00", "\\0")  # NUL as \0
    if value is None:
        return "nothing"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, dict):
        return "a mapping"
    if isinstance(value, list):
        return f"a list of {len(value)}"
    text = repr(value)
    return text if len(text) <= 40 else text[:40] + "..."


def check_regular_file(path: Path, what: str) -> None:
    """Refuse a missing path, a directory or a special file (FIFO, device) before opening it."""
    try:
        st = path.stat()
    except FileNotFoundError:
        raise ProfileError(f"{path}: no such {what} file") from None
    except OSError as exc:
        raise ProfileError(f"{path}: cannot read: {exc.strerror}") from None
    if stat.S_ISDIR(st.st_mode):
        raise ProfileError(f"{path}: is a directory, not a {what} file")
    if not stat.S_ISREG(st.st_mode):
        raise ProfileError(f"{path}: not a regular file (a FIFO or device), not a {what} file")
    if st.st_size > MAX_BYTES:
        raise ProfileError(f"{path}: {st.st_size} bytes; a {what} file is at most {MAX_BYTES}")


def parse_yaml(text: str, source: str) -> Any:
    """YAML text to plain data, strictly (duplicate keys, depth); errors name line and column."""
    try:
        loader = _StrictCLoader if len(text) <= C_MAX_CHARS else _StrictLoader
        return yaml.load(text, Loader=loader)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        problem = getattr(exc, "problem", None) or "invalid YAML"
        if "maximum nesting depth" in problem:  # PyYAML >= 6.0.5 refuses before our loader does
            problem = f"nested deeper than {MAX_DEPTH} levels"
        raise ProfileError(f"{source}: not valid YAML{where}: {problem}") from None
    except RecursionError:  # pragma: no cover - MAX_DEPTH stops it first
        raise ProfileError(f"{source}: nested too deep") from None


def read_yaml(path: Path, what: str) -> dict[str, Any]:
    """A configuration file's top-level mapping (empty file: {}), or a one-line ProfileError."""
    check_regular_file(path, what)
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise ProfileError(f"{path}: cannot read: {exc.strerror}") from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ProfileError(f"{path}: not UTF-8 text (byte {exc.start} is 0x{raw[exc.start]:02x})") from None
    if "\x00" in text:
        raise ProfileError(f"{path}: contains a NUL character (byte {raw.index(0)}): not a text file")
    data = parse_yaml(text, str(path))
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise ProfileError(f"{path}: expected a mapping at the top level, got {describe(data)}")
    return data


# -- --set overrides ------------------------------------------------------------------
_KEY = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")


def _shown(text: str) -> str:
    """An override as given, made printable on one line (NUL, newlines escaped; at most 80)."""
    out = text.encode("unicode_escape").decode("ascii")
    return out if len(out) <= 80 else out[:80] + "..."


def _parse_override(text: str) -> tuple[list[str], Any]:
    shown = _shown(text)
    if "=" not in text or not text.split("=", 1)[0].strip():
        raise ProfileError(f"--set {shown}: expected key.path=value")
    path, raw = text.split("=", 1)
    keys = path.strip().split(".")
    for k in keys:
        if not _KEY.match(k):
            what = "an empty segment" if not k else f"segment {describe(k)} (letters, digits, _)"
            raise ProfileError(f"--set {shown}: {what} in the key path")
    try:
        value = parse_yaml(raw, f"--set {path}") if raw.strip() else ""
    except ProfileError:
        value = raw
    if isinstance(value, str):  # YAML 1.1 reads 1e-3 as text; a number is what was meant
        try:
            value = float(value)
        except ValueError:
            pass
    return keys, value


def _merge(node: dict[str, Any], key: str, value: Any) -> None:
    """Set node[key] = value; a mapping is merged into an existing mapping, key by key."""
    old = node.get(key)
    if isinstance(value, dict) and isinstance(old, dict):
        for k, v in value.items():
            _merge(old, k, v)
    else:
        node[key] = value


def apply_overrides(data: dict[str, Any], overrides: list[str]) -> dict[str, Any]:
    """Apply `a.b.c=value` entries (values parsed as YAML) to a raw configuration mapping.

    A mapping value is merged into the mapping already at that path (`--set
    nodes.companion={ts_s: 0.03}` keeps the file's controller); any other value replaces it.
    """
    for text in overrides:
        keys, value = _parse_override(text)
        node = data
        for k in keys[:-1]:
            nxt = node.get(k)
            if nxt is None:
                nxt = node[k] = {}
            if not isinstance(nxt, dict):
                raise ProfileError(f"--set {_shown(text)}: {k} is not a mapping")
            node = nxt
        _merge(node, keys[-1], value)
    return data


# -- msgspec conversion with key-path errors ---------------------------------------------
_AT = re.compile(r"^(?P<msg>.*) - at `\$(?P<path>.*)`$", re.S)
_SEG = re.compile(r"\.([^.\[]+)|\[(\d+)\]|\['((?:[^'\\]|\\.)*)'\]")


def _segments(path: str) -> list[str | int]:
    out: list[str | int] = []
    for m in _SEG.finditer(path):
        name, index, key = m.groups()
        out.append(int(index) if index is not None else (name if name is not None else key))
    return out


def _unwrap(t: Any) -> Any:
    while isinstance(t, msgspec.inspect.Metadata):
        t = t.type
    return t


def _child(t: Any, seg: str | int) -> Any:
    t = _unwrap(t)
    if isinstance(t, msgspec.inspect.StructType):
        for f in t.fields:
            if f.encode_name == seg:
                return f.type
        return None
    if isinstance(t, (msgspec.inspect.ListType, msgspec.inspect.DictType)):
        return t.item_type if isinstance(t, msgspec.inspect.ListType) else t.value_type
    return None


def _bounds(t: Any, fmt: str = "g") -> str:
    parts = []
    for attr, sym in (("gt", ">"), ("ge", ">="), ("lt", "<"), ("le", "<=")):
        v = getattr(t, attr, None)
        if v is not None:
            parts.append(f"{sym} {v:{fmt}}")
    return " and ".join(parts)


def expected(t: Any) -> str:
    """What a schema type accepts, in words, with every bound."""
    t = _unwrap(t)
    ins = msgspec.inspect
    if isinstance(t, ins.StructType):
        return "a mapping"
    if isinstance(t, ins.LiteralType):
        return "one of " + ", ".join(str(v) for v in t.values)
    if isinstance(t, ins.FloatType):
        b = _bounds(t)
        return "a number" + (f" {b}" if b else "")
    if isinstance(t, ins.IntType):
        b = _bounds(t, "d")
        return "a whole number" + (f" {b}" if b else "")
    if isinstance(t, ins.BoolType):
        return "true or false"
    if isinstance(t, ins.StrType):
        if t.pattern:
            return f"text matching {t.pattern}"
        return "text" + (f" of at most {t.max_length} characters" if t.max_length else "")
    if isinstance(t, ins.ListType):
        n0, n1 = t.min_length, t.max_length
        if n0 is not None and n0 == n1:
            count = f"{n0} values"
        elif n1 is not None:
            count = f"{n0 or 0} to {n1} values"
        else:
            count = "values" if not n0 else f"at least {n0} values"
        return f"a list of {count}, each {expected(t.item_type)}"
    if isinstance(t, ins.DictType):
        return "a mapping"
    if isinstance(t, ins.UnionType):
        return " or ".join(expected(x) for x in t.types)
    return "a value"


@functools.lru_cache(maxsize=32)
def _type_info(tp: Any) -> Any:
    """msgspec's description of a schema (10 ms to build for a profile: built once)."""
    return msgspec.inspect.type_info(tp)


def _literal_order(cls: type, name: Any) -> tuple[Any, ...]:
    """A Literal field's choices in the order the schema declares them."""
    tp = typing.get_type_hints(cls, include_extras=True).get(name)
    while typing.get_origin(tp) is typing.Annotated:
        tp = typing.get_args(tp)[0]
    return typing.get_args(tp)


def _given(data: Any, segs: list[str | int]) -> tuple[bool, Any]:
    node = data
    for s in segs:
        try:
            node = node[s]
        except (KeyError, IndexError, TypeError):
            return False, None
    return True, node


def _dotted(segs: list[str | int]) -> str:
    out = ""
    for s in segs:
        out += f"[{s}]" if isinstance(s, int) else (f".{s}" if out else str(s))
    return out


def convert(data: Any, tp: type[T], source: str) -> T:
    """`msgspec.convert(data, tp)`; a ValidationError becomes `source: key.path: expected X, got Y`."""
    try:
        return msgspec.convert(data, tp)
    except msgspec.ValidationError as exc:
        raise ProfileError(f"{source}: {explain(exc, data, tp)}") from None
    except RecursionError:
        raise ProfileError(f"{source}: nested too deep") from None


def explain(exc: msgspec.ValidationError, data: Any, tp: Any) -> str:
    """One line for a msgspec ValidationError: key path, what was expected, what was given."""
    text = str(exc)
    key = re.match(r"^.* - at `key` in `\$(?P<path>.*)`$", text, re.S)
    if key:  # a mapping key that is not text (a number, null, a list)
        segs = _segments(key["path"])
        found, node = _given(data, segs)
        bad = next((k for k in node if not isinstance(k, str)), None) if found and isinstance(node, dict) else None
        where = _dotted(segs)
        return f"{where + ': ' if where else ''}key {describe(bad)} is not a name (keys are text)"
    m = _AT.match(text)
    segs = _segments(m["path"]) if m else []
    msg = m["msg"] if m else text
    where = _dotted(segs)
    prefix = f"{where}: " if where else ""
    unknown = re.match(r"Object contains unknown field `(.*)`", msg, re.S)
    schema: Any = _type_info(tp)
    parent: Any = None
    for s in segs:
        parent = _unwrap(schema) if schema is not None else None
        schema = _child(schema, s) if schema is not None else None
    if unknown:
        key = unknown[1]
        st = _unwrap(schema)
        known = ", ".join(f.encode_name for f in st.fields) if isinstance(st, msgspec.inspect.StructType) else ""
        name = f"{where}.{key}" if where else key
        return f"{name}: unknown key" + (f" (known: {known})" if known else "")
    if msg.startswith("Object missing required field"):
        field = msg.split("`")[1]
        return f"{prefix}missing required key {field}"
    found, value = _given(data, segs)
    want = expected(schema) if schema is not None else msg[0].lower() + msg[1:]
    if isinstance(_unwrap(schema), msgspec.inspect.LiteralType) and isinstance(parent, msgspec.inspect.StructType):
        want = "one of " + ", ".join(map(str, _literal_order(parent.cls, segs[-1])))
    got = describe(value) if found else "nothing"
    return f"{prefix}expected {want}, got {got}"
