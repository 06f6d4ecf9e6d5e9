"""Reading a scenario file safely: a regular file within a size limit, YAML (``yaml.safe_load``,
never ``eval``) within node, depth and alias-expansion limits, no control characters, and the
one-line :class:`ScenarioError` that every failure of a scenario raises."""

from __future__ import annotations

import math
import os
import re
import reprlib
import stat
import unicodedata
from typing import Any

import yaml



# Limits on what a scenario may ask for (docs/scenarios.md, "Limits"): each rules out input that
# cannot be parsed, checked or run in bounded time and memory.
MAX_FILE_BYTES = 1 << 20  # a scenario file of more than 1 MiB is refused unread
MAX_YAML_TEXT_NODES = 20_000  # scalars + collections as written (a shipped scenario has ~300)
MAX_YAML_NODES = 100_000  # scalars + collections after alias expansion (a 650-byte alias bomb has ~10^9)
MAX_YAML_DEPTH = 32  # nesting of mappings / lists (a scenario needs 6)
MAX_NAME_CHARS = 100  # scenario and variant names (one path component)

class ScenarioError(ValueError):
    """A scenario is invalid. ``str(err)`` is one line: ``<key.path>: <reason>``."""

    def __init__(self, path: str, reason: str) -> None:
        path = " ".join(str(path).split())
        self.path = path if len(path) <= 200 else path[:200] + "..."  # a key of the file can be long
        reason = " ".join(str(reason).split())  # one line, always
        self.reason = reason if len(reason) <= 500 else reason[:500] + "..."
        super().__init__(f"{path}: {self.reason}" if path else self.reason)


_REPR = reprlib.Repr()
_REPR.maxstring = _REPR.maxother = 60
_REPR.maxlist = _REPR.maxtuple = _REPR.maxdict = _REPR.maxset = 4
_REPR.maxlevel = 2


def _short(value: Any) -> str:
    """A bounded repr for messages: never formats more than a few elements of a (possibly
    alias-expanded) value."""
    return _REPR.repr(value)


# ---- bounded YAML --------------------------------------------------------------------------

class _Refused(Exception):
    """A YAML document refused by a limit (the reason is one line)."""


# libyaml's parser when present (about 25x faster than PyYAML's own), else PyYAML's; both safe.
_YAML_LOADER = getattr(yaml, "CSafeLoader", yaml.SafeLoader)


def _prescan(text: str) -> None:
    """Count nesting depth and values on the event stream (iterative, nothing is built), so that
    the composer, which recurses, only ever sees bounded input."""
    depth = nodes = 0
    for ev in yaml.parse(text, Loader=_YAML_LOADER):
        if isinstance(ev, (yaml.MappingStartEvent, yaml.SequenceStartEvent)):
            depth += 1
            nodes += 1
            if depth > MAX_YAML_DEPTH:
                raise _Refused(f"nesting deeper than {MAX_YAML_DEPTH} levels (line {ev.start_mark.line + 1})")
        elif isinstance(ev, (yaml.MappingEndEvent, yaml.SequenceEndEvent)):
            depth -= 1
        elif isinstance(ev, (yaml.ScalarEvent, yaml.AliasEvent)):
            nodes += 1
        if nodes > MAX_YAML_TEXT_NODES:
            raise _Refused(f"more than {MAX_YAML_TEXT_NODES} values in the text")


def _graph_size(root: yaml.Node, max_nodes: int = MAX_YAML_NODES) -> tuple[int, int]:
    """(values, depth) of a composed node graph once its aliases are expanded, without expanding it.

    Aliases make the graph a DAG whose tree can be exponentially larger than the text (an alias
    bomb); sizes are summed with memoisation in one iterative pass, so the cost is that of the
    text. Stops with :class:`_Refused` as soon as a subtree exceeds ``max_nodes`` values, and on a
    recursive alias (a node containing itself).
    """
    size: dict[int, int] = {}
    depth: dict[int, int] = {}
    on_path: set[int] = set()

    def children(n: yaml.Node) -> list[yaml.Node]:
        if isinstance(n, yaml.SequenceNode):
            return list(n.value)
        if isinstance(n, yaml.MappingNode):
            return [x for kv in n.value for x in kv]
        return []

    stack: list[tuple[yaml.Node, bool]] = [(root, False)]
    while stack:
        n, done = stack.pop()
        if done:
            on_path.discard(id(n))
            ch = children(n)
            size[id(n)] = 1 + sum(size[id(c)] for c in ch)
            depth[id(n)] = 1 + max((depth[id(c)] for c in ch), default=0)
            if size[id(n)] > max_nodes:
                raise _Refused(f"more than {max_nodes} values after expanding aliases (an alias bomb?)")
            continue
        if id(n) in size:
            continue
        if id(n) in on_path:
            raise _Refused("a recursive alias (a value that contains itself)")
        on_path.add(id(n))
        stack.append((n, True))
        for c in children(n):
            if id(c) in on_path:
                raise _Refused("a recursive alias (a value that contains itself)")
            if id(c) not in size:
                stack.append((c, False))
    return size[id(root)], depth[id(root)]


def _safe_yaml(text: str) -> Any:
    """``yaml.safe_load`` of one document within the node and depth limits (raises _Refused or
    yaml.YAMLError). Returns None for an empty document."""
    _prescan(text)
    loader = _YAML_LOADER(text)
    try:
        node = loader.get_single_node()
        if node is None:
            return None
        if _graph_size(node)[1] > MAX_YAML_DEPTH:
            raise _Refused(f"nesting deeper than {MAX_YAML_DEPTH} levels after expanding aliases")
        try:
            return loader.construct_document(node)
        except (ValueError, OverflowError, TypeError) as e:  # e.g. an integer of more than 4300 digits
            raise _Refused(f"a value cannot be read ({_first_line(e)[:80]})") from None
    finally:
        loader.dispose()


def _check_strings(data: Any, where: str = "") -> None:
    """Refuse NUL and other control characters in every key and string (iterative walk)."""
    stack: list[tuple[Any, str]] = [(data, where)]
    while stack:
        v, path = stack.pop()
        if isinstance(v, str):
            bad = next((ch for ch in v if unicodedata.category(ch) == "Cc" and ch not in "\t\n\r"), None)
            if bad is not None:
                raise ScenarioError(path or "(top level)", f"contains the control character U+{ord(bad):04X} (NUL bytes and control characters are not allowed)")
        elif isinstance(v, dict):
            for k, x in v.items():
                kp = f"{path}.{k}" if path else str(k)
                if isinstance(k, str):
                    stack.append((k, kp))
                stack.append((x, kp))
        elif isinstance(v, list):
            for i, x in enumerate(v):
                stack.append((x, f"{path}[{i}]"))


def _check_component(value: Any, key: str, what: str) -> str:
    """A scenario or variant name used as one folder name: a non-empty string of at most
    :data:`MAX_NAME_CHARS` characters, no path separator, not ``.`` or ``..``, no control or
    invisible-format characters, no leading or trailing space."""
    if not isinstance(value, str):
        raise ScenarioError(key, f"{what} must be a string, got {_short(value)}")
    why = None
    if not value:
        why = "must not be empty"
    elif len(value) > MAX_NAME_CHARS:
        why = f"must be at most {MAX_NAME_CHARS} characters, got {len(value)}"
    elif "/" in value or "\\" in value or (os.sep in value) or (os.altsep and os.altsep in value):
        why = "must not contain a path separator"
    elif value in (".", "..") or set(value) == {"."}:
        why = f"must not be {value!r}"
    elif any(unicodedata.category(ch)[0] in "CZ" and ch != " " for ch in value):
        why = "must not contain control, format or line-break characters"
    elif value != value.strip():
        why = "must not start or end with a space"
    elif value.startswith("-"):
        why = "must not start with '-'"
    if why:
        raise ScenarioError(key, f"{what} {_short(value)} is used as a folder name and {why}")
    return value


_YAML11_EXP = re.compile(r"'[-+]?(\d+\.?|\.\d+)\d*[eE][-+]?\d+'")


def _yaml11_hint(reason: str) -> str:
    """YAML 1.1 (PyYAML) reads 1e308 (no dot, or no exponent sign) as a string: say so."""
    m = _YAML11_EXP.search(reason)
    if m is None or "YAML 1.1" in reason:
        return reason
    txt = m.group(0).strip("'")
    try:
        x = float(txt)
    except ValueError:
        return reason
    if "an integer" in reason:
        if not (math.isfinite(x) and x.is_integer() and abs(x) < 1e18):
            return reason
        suggestion = str(int(x))
    else:  # the same digits in the form YAML 1.1 reads as a float: a dot and a signed exponent
        mant, exp = re.split("[eE]", txt)
        suggestion = (mant if "." in mant else mant + ".0") + "e" + (exp if exp[0] in "+-" else "+" + exp)
    how = "without a dot" if "." not in re.split("[eE]", txt)[0] else "without a sign in the exponent"
    return f"{reason} (YAML 1.1 reads {txt} {how} as a string: write {suggestion})"


def _first_line(e: BaseException) -> str:
    return " ".join(str(e).split())


def _read_scenario_bytes(path: str) -> bytes:
    """The bytes of a regular file of at most :data:`MAX_FILE_BYTES`; the file type is checked
    on the descriptor (opened O_NONBLOCK, so a FIFO cannot block) before reading."""
    key = str(path)
    try:
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_NOCTTY", 0))
    except FileNotFoundError:
        raise ScenarioError(key, "no such file") from None
    except OSError as e:
        raise ScenarioError(key, f"cannot read ({e.strerror})") from None
    try:
        st = os.fstat(fd)
        if stat.S_ISDIR(st.st_mode):
            raise ScenarioError(key, "is a directory, not a scenario file")
        if not stat.S_ISREG(st.st_mode):
            raise ScenarioError(key, "not a regular file")
        if st.st_size > MAX_FILE_BYTES:
            raise ScenarioError(key, f"file too large ({st.st_size} bytes; a scenario is at most {MAX_FILE_BYTES})")
        chunks, n = [], 0
        while n <= MAX_FILE_BYTES:
            try:
                b = os.read(fd, MAX_FILE_BYTES + 1 - n)
            except OSError as e:
                raise ScenarioError(key, f"cannot read ({e.strerror})") from None
            if not b:
                break
            chunks.append(b)
            n += len(b)
        if n > MAX_FILE_BYTES:
            raise ScenarioError(key, f"file too large (a scenario is at most {MAX_FILE_BYTES} bytes)")
        return b"".join(chunks)
    finally:
        os.close(fd)


def load_raw(path: str) -> dict[str, Any]:
    """Parse a scenario file into a plain dict (safe YAML within the limits of docs/scenarios.md)."""
    key = str(path)
    data_bytes = _read_scenario_bytes(path)
    if b"\x00" in data_bytes:
        at = data_bytes.index(bytes(1))
        line = data_bytes.count(b"\n", 0, at) + 1
        raise ScenarioError(key, f"not a text file (a NUL byte at line {line}, offset {at})")
    try:
        text = data_bytes.decode("utf-8")
    except UnicodeDecodeError as e:
        raise ScenarioError(key, f"not UTF-8 text (byte 0x{data_bytes[e.start]:02x} at offset {e.start})") from None
    try:
        data = _safe_yaml(text)
    except _Refused as e:
        raise ScenarioError(key, f"refused: {e}") from None
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None)
        where = f"line {mark.line + 1}" if mark is not None else "file"
        why = getattr(e, "problem", None) or _first_line(e)
        raise ScenarioError(key, f"not valid YAML at {where}: {' '.join(str(why).split())[:120]}") from None
    if data is None:
        raise ScenarioError(key, "empty scenario (the file holds no YAML mapping)")
    if not isinstance(data, dict):
        raise ScenarioError(key, f"top level must be a mapping, got {type(data).__name__}")
    _check_strings(data)
    return data
