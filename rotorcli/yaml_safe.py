"""The one YAML reader of the tool's input files (rig, truth and identification parameters).

PyYAML's ``safe_load`` builds no Python objects but still accepts what a rig file must not
contain: a repeated key (the last one silently wins), an alias bomb that expands a few lines
into millions of nodes, nesting deep enough to exhaust the recursion limit, and any size.
:func:`load_mapping` reads with the limits below and turns every problem into an
:class:`~rotorcli.errors.InputError` (exit code 2) naming the file and, where there is one,
the line and the key path.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml
from yaml.composer import Composer
from yaml.constructor import SafeConstructor
from yaml.nodes import MappingNode, Node, ScalarNode, SequenceNode
from yaml.resolver import Resolver

from .errors import InputError
from .units import brief

#: largest input file, bytes: the bundled rigs are under 10 kB
MAX_FILE_BYTES = 1 << 20
#: deepest nesting of mappings, sequences and their values: the rig schema needs 6
MAX_DEPTH = 32
#: YAML nodes that aliases may repeat in all (each alias counts the size of what it
#: repeats); the bundled files use no aliases, and a recursive alias is refused outright
MAX_ALIAS_NODES = 1000

_MERGE_TAG = "tag:yaml.org,2002:merge"


def key_path(parts: tuple | list) -> str:
    """``("members", 0, "z0")`` -> ``"members[0].z0"``; () -> ``"(top level)"``."""
    out = ""
    for part in parts:
        if isinstance(part, int):
            out += f"[{part}]"
        else:
            out += ("." if out else "") + str(part)
    return out or "(top level)"


def read_text(path: str | Path) -> str:
    """The UTF-8 text of ``path``, refusing files larger than MAX_FILE_BYTES and binary ones."""
    p = Path(path)
    try:
        with p.open("rb") as fh:
            data = fh.read(MAX_FILE_BYTES + 1)
    except OSError as exc:
        raise InputError(f"cannot read the file: {exc.strerror}", file=str(p)) from None
    check_size(len(data), str(p))
    text = decode_text(data, str(p))
    return text.replace("\r\n", "\n").replace("\r", "\n")  # as Path.read_text reads it


def check_size(n_bytes: int, file: str) -> None:
    if n_bytes > MAX_FILE_BYTES:
        raise InputError(f"the file is larger than {MAX_FILE_BYTES} bytes (1 MiB), too large "
                         "for a configuration file", file=file)


def decode_text(data: bytes, file: str) -> str:
    """``data`` as UTF-8 text; a NUL byte or invalid UTF-8 means a binary file."""
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise InputError(f"not UTF-8 text (byte 0x{data[exc.start]:02x} at offset "
                         f"{exc.start}): a binary file?", file=file) from None
    if "\x00" in text:
        raise InputError(f"not text: NUL byte at offset {text.index(chr(0))} (a binary file?)",
                         file=file)
    return text.removeprefix("\ufeff")


class _Refused(Exception):
    """A limit of this module was hit while reading (turned into an InputError)."""

    def __init__(self, message: str, node_or_mark: Any = None, path: str | None = None):
        super().__init__(message)
        mark = getattr(node_or_mark, "start_mark", node_or_mark)
        self.where = f"line {mark.line + 1}, column {mark.column + 1}" if mark else None
        self.path = path


try:
    from yaml._yaml import CParser
except ImportError:  # pragma: no cover - PyYAML built without libyaml
    CParser = None

if CParser is not None:

    class _Base(Composer, CParser, SafeConstructor, Resolver):  # type: ignore[misc]
        """libyaml's parser (5x faster events) under PyYAML's own composer, so that the
        composing below can count and refuse."""

        def __init__(self, text: str):
            CParser.__init__(self, text)
            Composer.__init__(self)
            SafeConstructor.__init__(self)
            Resolver.__init__(self)

else:  # pragma: no cover - PyYAML built without libyaml
    _Base = yaml.SafeLoader  # type: ignore[misc,assignment]


class _Loader(_Base):
    """A safe loader that tracks the key path, the depth and the nodes aliases repeat."""

    def __init__(self, text: str):
        super().__init__(text)
        self._path: list[Any] = []  # key path of the node being composed
        self._paths: dict[int, str] = {}  # id(node) -> key path, for messages
        self._sizes: dict[int, int] = {}  # id(node) -> nodes in it, aliases expanded
        self._alias_nodes = 0

    # -- composing: depth, aliases, paths ------------------------------------------------
    def compose_node(self, parent: Node | None, index: Any) -> Node:
        label = _label(index)
        self._path.append(label)
        try:
            if len(self._path) > MAX_DEPTH:
                raise _Refused(f"nesting deeper than {MAX_DEPTH} levels is not allowed",
                               self.peek_event().start_mark, self._where())
            if self.check_event(yaml.AliasEvent):
                return self._alias()
            node = super().compose_node(parent, index)
            self._sizes[id(node)] = 1 + sum(self._sizes.get(id(c), 1) for c in _children(node))
            self._paths.setdefault(id(node), self._where())
            return node
        finally:
            self._path.pop()

    def _alias(self) -> Node:
        event = self.peek_event()
        if event.anchor in self.anchors and id(self.anchors[event.anchor]) not in self._sizes:
            raise _Refused(f"alias *{event.anchor} refers to the node that contains it; "
                           "recursive aliases are not allowed", event.start_mark, self._where())
        node = super().compose_node(None, None)  # consumes the alias (or fails as undefined)
        self._alias_nodes += self._sizes[id(node)]
        if self._alias_nodes > MAX_ALIAS_NODES:
            raise _Refused(f"aliases repeat more than {MAX_ALIAS_NODES} YAML nodes in all "
                           "(an alias bomb?); write the values out", event.start_mark,
                           self._where())
        return node

    def _where(self) -> str:
        return key_path([p for p in self._path if p is not None])

    # -- constructing: duplicate keys --------------------------------------------------
    def construct_mapping(self, node: MappingNode, deep: bool = False) -> dict:
        if isinstance(node, MappingNode):
            self._refuse_duplicates(node)
        return super().construct_mapping(node, deep=deep)

    def _refuse_duplicates(self, node: MappingNode) -> None:
        seen: dict[Any, Node] = {}
        for key_node, _ in node.value:
            if key_node.tag == _MERGE_TAG:
                continue  # merged keys may be overridden: that is what a merge is for
            key = self.construct_object(key_node, deep=True)
            try:
                first = seen.setdefault(key, key_node)
            except TypeError:
                continue  # unhashable: SafeConstructor reports it
            if first is not key_node:
                base = self._paths.get(id(node), "(top level)")
                path = key_path(([] if base == "(top level)" else [base]) + [key])
                mark = first.start_mark
                raise _Refused(f"duplicate key {brief(key)} (first at line {mark.line + 1}, "
                               f"column {mark.column + 1}); duplicate keys are not allowed",
                               key_node, path)

    # -- constructing: values PyYAML cannot make (it raises ValueError, KeyError, ...) -------
    def construct_object(self, node: Node, deep: bool = False) -> Any:
        try:
            return super().construct_object(node, deep=deep)
        except (ValueError, TypeError, KeyError, AttributeError, OverflowError) as exc:
            tag = node.tag.rsplit(":", 1)[-1]
            if tag == "int" and "digits" in str(exc):  # beyond sys.get_int_max_str_digits()
                problem = "the integer has too many digits for a number"
            else:
                problem = f"cannot read {brief(node.value)} as a YAML {tag}"
            raise _Refused(problem, node, self._paths.get(id(node))) from None


def _label(index: Any) -> Any:
    """The key-path part of a child composed at ``index`` (an int, a key node, or None)."""
    if isinstance(index, int):
        return index
    if isinstance(index, ScalarNode):
        return index.value
    if isinstance(index, Node):
        return "?"  # a complex key
    return None  # a key itself, or the document


def _children(node: Node) -> list[Node]:
    if isinstance(node, SequenceNode):
        return list(node.value)
    if isinstance(node, MappingNode):
        return [n for pair in node.value for n in pair]
    return []


def _document(text: str) -> Any:
    loader = _Loader(text)
    try:
        return loader.get_single_data()
    finally:
        loader.dispose()


def safe_load(text: str, file: str) -> Any:
    """Parse one YAML document ``text`` with the limits of this module; ``file`` names it in
    errors. An empty document is refused."""
    check_size(len(text.encode("utf-8", "surrogatepass")), file)
    if "\x00" in text:
        raise InputError("not text: it contains a NUL character (a binary file?)", file=file)
    try:
        data = _document(text)
    except _Refused as exc:
        message = f"{exc.where}: {exc}" if exc.where else str(exc)
        raise InputError(message, file=file, field=exc.path) from None
    except yaml.YAMLError as exc:
        raise InputError(yaml_problem(exc), file=file) from None
    except UnicodeError:  # a lone surrogate in text that did not come from a file
        raise InputError("not UTF-8 text", file=file) from None
    except RecursionError:  # not reached within MAX_DEPTH; a safety net
        raise InputError(f"nesting too deep (allowed: {MAX_DEPTH} levels)", file=file) from None
    if data is None:
        raise InputError("the file is empty: no YAML document (or only `null`)", file=file)
    return data


def load_mapping(text: str, file: str, what: str) -> dict:
    """:func:`safe_load` of a document whose top level must be a mapping of ``what``."""
    data = safe_load(text, file)
    if not isinstance(data, dict):
        raise InputError(f"the top level must be a mapping of {what}, not a "
                         f"{type(data).__name__}", file=file)
    return data


def yaml_problem(exc: yaml.YAMLError) -> str:
    """One line: where the YAML is broken and how."""
    mark = getattr(exc, "problem_mark", None)
    problem = getattr(exc, "problem", None) or str(exc)
    context = getattr(exc, "context", None)
    text = f"not valid YAML: {problem}" + (f" ({context})" if context else "")
    if mark is not None:
        text = f"line {mark.line + 1}, column {mark.column + 1}: {text}"
    return " ".join(text.split())
