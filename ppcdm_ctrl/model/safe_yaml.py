"""Read a config file's bytes and parse its YAML with every cost bounded.

A config file is input the rig computer must survive: the daemon re-reads it on SIGHUP while the
control loop runs. So, before any value reaches a model:

* only a regular file is read (a FIFO would block, ``/dev/zero`` would fill the memory), and at
  most :data:`MAX_FILE_BYTES` of it;
* a key repeated in one mapping is refused (PyYAML keeps the last one silently: a second
  ``controller: {}`` would reset every limit to its default);
* nesting deeper than :data:`MAX_NESTING` is refused (PyYAML's composer recurses: 50 000 ``[``
  end in a RecursionError);
* the document may hold at most :data:`MAX_NODES` values *counted with every alias expanded*:
  PyYAML shares an aliased node, so parsing a "billion laughs" file is quick, but everything
  after it (validation, deep copies of overlays, the repr in an error message) walks the
  expansion, 10**9 values. Counting during composition costs one addition per alias, so such a
  file is refused after reading it once.

The parser is libyaml's (PyYAML's C extension) when present, with PyYAML's own composer on top:
the C composer cannot be bounded, and pure-Python scanning is slow (measured: 21 s for a 1 MiB
file of 50 000 values on the loaded 2-core build machine; 3 s with libyaml's parser).
"""

from __future__ import annotations

import os
import reprlib
import stat
from pathlib import Path
from typing import Any

from yaml.composer import Composer
from yaml.constructor import SafeConstructor
from yaml.error import MarkedYAMLError
from yaml.events import AliasEvent
from yaml.resolver import Resolver

#: A rig file is ~6 KB and the longest shipped scenario under 1 KB; 1 MiB leaves room for long,
#: commented scenario files and keeps the read and the memory of a wrong file small. Parsing
#: time is bounded by MAX_NODES, not by this (comments and long strings are cheap for libyaml).
MAX_FILE_BYTES = 1 << 20
#: config/rig.yaml nests 4 deep; scenarios 5. 32 is far beyond any real file and far below
#: Python's recursion limit (about 3 frames per level in the composer).
MAX_NESTING = 32
#: config/rig.yaml has ~330 values; 20 000 allows scenarios with thousands of moves or faults
#: while bounding the validation that follows (~0.1 s) and the parse (~1 s on a loaded machine).
MAX_NODES = 20_000
#: The longest a value is printed in an error message.
MAX_VALUE_CHARS = 80

_MERGE_TAG = "tag:yaml.org,2002:merge"
_repr = reprlib.Repr()
_repr.maxstring = MAX_VALUE_CHARS
_repr.maxother = MAX_VALUE_CHARS
_repr.maxlevel = 3


def clip(text: str, limit: int = MAX_VALUE_CHARS) -> str:
    """*text* cut to *limit* characters, ``...`` marking a cut."""
    return text if len(text) <= limit else text[: max(limit - 3, 0)] + "..."


def short(value: Any) -> str:
    """A repr of *value* of at most MAX_VALUE_CHARS characters, whatever its size or depth
    (reprlib never builds the full repr of a big container)."""
    return clip(_repr.repr(value))


class YamlRefusedError(MarkedYAMLError):
    """Valid YAML that a config file must not contain (a repeated key, an alias bomb, ...)."""

    def __init__(self, problem: str, mark: Any) -> None:
        super().__init__(problem=problem, problem_mark=mark)


class FileRefusedError(Exception):
    """A path that is not a readable regular file of at most MAX_FILE_BYTES."""


def _what(mode: int) -> str:
    if stat.S_ISDIR(mode):
        return "a directory"
    if stat.S_ISFIFO(mode):
        return "a FIFO (named pipe)"
    if stat.S_ISCHR(mode):
        return "a character device"
    if stat.S_ISBLK(mode):
        return "a block device"
    if stat.S_ISSOCK(mode):
        return "a socket"
    return "not a regular file"


def _refuse_unless_regular(st: os.stat_result, limit: int) -> None:
    if stat.S_ISDIR(st.st_mode):
        raise FileRefusedError("is a directory, not a file")
    if not stat.S_ISREG(st.st_mode):
        raise FileRefusedError(f"is {_what(st.st_mode)}, not a regular file: not read")
    if st.st_size > limit:
        raise FileRefusedError(f"is {st.st_size} bytes; a config file may have at most {limit}")


def read_bytes(path: str | Path, limit: int = MAX_FILE_BYTES) -> bytes:
    """The bytes of the regular file *path*, refused if it has more than *limit*.

    The path is checked with ``stat`` before it is opened (a FIFO is never opened for reading
    without O_NONBLOCK, a device never read), and again on the open descriptor, in case the file
    was swapped in between; at most *limit* + 1 bytes are read.

    :raises FileRefusedError: not a regular file, or too big.
    :raises OSError: missing, unreadable.
    """
    _refuse_unless_regular(os.stat(path), limit)
    flags = os.O_RDONLY | os.O_NONBLOCK | os.O_NOCTTY | getattr(os, "O_CLOEXEC", 0)
    fd = os.open(path, flags)
    with os.fdopen(fd, "rb") as f:
        _refuse_unless_regular(os.fstat(fd), limit)
        data = f.read(limit + 1)
    if len(data) > limit:
        raise FileRefusedError(f"has more than {limit} bytes; a config file may have {limit}")
    return data


class _BoundedComposer(Composer):
    """PyYAML's composer, counting values (aliases expanded) and nesting as it builds nodes."""

    def __init__(self) -> None:
        super().__init__()
        self._n_nodes = 0
        self._depth = 0
        self._sizes: dict[int, int] = {}  # id(anchored node) -> its size with aliases expanded

    def _count(self, n: int, mark: Any) -> None:
        self._n_nodes += n
        if self._n_nodes > MAX_NODES:
            raise YamlRefusedError(
                f"more than {MAX_NODES} values with the aliases expanded (an alias bomb?)", mark
            )

    def compose_node(self, parent: Any, index: Any) -> Any:
        event = self.peek_event()
        if isinstance(event, AliasEvent):
            node = super().compose_node(parent, index)  # raises on an undefined alias
            size = self._sizes.get(id(node))
            if size is None:  # its anchor's node is still being composed
                raise YamlRefusedError(
                    f"alias *{clip(str(event.anchor))} is used inside the node it names (a loop)",
                    event.start_mark,
                )
            self._count(size, event.start_mark)
            return node
        if self._depth >= MAX_NESTING:
            raise YamlRefusedError(f"nested more than {MAX_NESTING} levels deep", event.start_mark)
        before = self._n_nodes
        self._count(1, event.start_mark)
        self._depth += 1
        try:
            node = super().compose_node(parent, index)
        finally:
            self._depth -= 1
        if getattr(event, "anchor", None) is not None:
            self._sizes[id(node)] = self._n_nodes - before
        return node


class _StrictConstructor(SafeConstructor):
    """PyYAML's safe constructor, refusing a key given twice in one mapping."""

    def __init__(self) -> None:
        super().__init__()
        self._keys_checked: set[int] = set()

    def flatten_mapping(self, node: Any) -> None:
        # every mapping passes here before its merge keys (<<) rewrite node.value, also a
        # mapping merged into another before its own turn: check the keys as written, once
        if id(node) not in self._keys_checked:
            self._keys_checked.add(id(node))
            self._refuse_repeated_keys(node)
        super().flatten_mapping(node)

    def _refuse_repeated_keys(self, node: Any) -> None:
        first_line: dict[Any, int] = {}
        for key_node, _ in node.value:
            if key_node.tag == _MERGE_TAG:
                continue
            key = self.construct_object(key_node, deep=True)
            try:
                line = first_line.get(key)
            except TypeError:  # unhashable: SafeConstructor reports it
                continue
            if line is not None:
                raise YamlRefusedError(
                    f"key {short(key)} given twice in one mapping (first on line {line}): "
                    "the second would silently replace the first",
                    key_node.start_mark,
                )
            first_line[key] = key_node.start_mark.line + 1


try:
    from yaml._yaml import CParser as _Parser

    class _Loader(_BoundedComposer, _Parser, _StrictConstructor, Resolver):
        """libyaml's parser, bounded composer, strict safe constructor."""

        def __init__(self, text: str) -> None:
            _Parser.__init__(self, text)
            _BoundedComposer.__init__(self)
            _StrictConstructor.__init__(self)
            Resolver.__init__(self)

except ImportError:  # pragma: no cover - PyYAML built without libyaml
    from yaml.parser import Parser
    from yaml.reader import Reader
    from yaml.scanner import Scanner

    # the same name as the libyaml loader above: one of the two is defined, by what PyYAML has
    class _Loader(_BoundedComposer, Reader, Scanner, Parser, _StrictConstructor, Resolver):  # type: ignore[no-redef]
        """PyYAML's pure-Python parser, bounded composer, strict safe constructor."""

        def __init__(self, text: str) -> None:
            Reader.__init__(self, text)
            Scanner.__init__(self)
            Parser.__init__(self)
            _BoundedComposer.__init__(self)
            _StrictConstructor.__init__(self)
            Resolver.__init__(self)


def parse(text: str) -> Any:
    """The one YAML document in *text* (None if empty), as ``yaml.safe_load`` would build it.

    :raises yaml.YAMLError: a syntax error, or :class:`YamlRefusedError` for a repeated key, nesting
        beyond MAX_NESTING, more than MAX_NODES values with aliases expanded, an alias loop.
    """
    loader = _Loader(text)
    try:
        return loader.get_single_data()
    finally:
        loader.dispose()


__all__ = [
    "MAX_FILE_BYTES",
    "MAX_NESTING",
    "MAX_NODES",
    "MAX_VALUE_CHARS",
    "FileRefusedError",
    "YamlRefusedError",
    "clip",
    "parse",
    "read_bytes",
    "short",
]
