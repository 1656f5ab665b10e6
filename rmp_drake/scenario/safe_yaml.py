"""Reading a scenario file safely: size, encoding and a YAML scan before anything is built.

:func:`read_scenario_text` and :func:`load_yaml_tree` refuse, with a
:class:`ScenarioError` naming the file (and the field where there is one), before
anything expensive happens:

* a missing file, a folder, an unreadable file, and anything but a regular file (a
  FIFO, a device, a socket: refused by its type, never read, so nothing blocks on it);
* a file larger than :data:`MAX_SCENARIO_BYTES` (checked with ``stat`` and by reading
  at most one byte more, so nothing larger is ever read or parsed);
* an encoding other than UTF-8: UTF-16/32 byte-order marks, NUL bytes (UTF-16/32
  without a mark, binary files), invalid UTF-8 (the byte and line are named); a UTF-8
  byte-order mark is accepted;
* YAML syntax errors (file:line:column and the problem, on one line), more than one
  document, nesting deeper than :data:`MAX_YAML_DEPTH`, a document whose alias
  expansion exceeds :data:`MAX_YAML_NODES` nodes (counted on the event stream, so an
  "alias bomb" is refused before anything is expanded), undefined, duplicate or
  recursive anchors, and duplicate mapping keys.

Every message is one line; every value it quotes is cut to :data:`MAX_QUOTED_CHARS`
characters (:func:`quote_value`). The schema of a scenario and what its values must
be are :mod:`rmp_drake.scenario.io`'s job; this module imports neither it nor Drake.
"""

import codecs
import math
import os
import reprlib
import stat
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

__all__ = [
    "MAX_NAME_CHARS",
    "MAX_QUOTED_CHARS",
    "MAX_SCENARIO_BYTES",
    "MAX_YAML_DEPTH",
    "MAX_YAML_NODES",
    "ScenarioError",
    "cut_name",
    "cut_text",
    "display_path",
    "load_yaml_tree",
    "one_line",
    "quote_value",
    "read_scenario_text",
]

#: Largest scenario file read (bytes): 1 MiB. The shipped files are 1.5-4.3 kB; a
#: scenario with a thousand targets is ~150 kB. Larger files are refused before reading.
MAX_SCENARIO_BYTES = 1 << 20
#: Largest number of YAML nodes a scenario document may have once its aliases are
#: expanded (the shipped files have ~50-800). Counted before anything is expanded.
MAX_YAML_NODES = 100_000
#: Deepest YAML nesting accepted (a scenario needs 4 levels: targets[k].p_WT[i]).
MAX_YAML_DEPTH = 32
#: Longest quotation of a value in an error message (characters).
MAX_QUOTED_CHARS = 80
#: Longest quotation of a name (a key, an anchor, an obstacle's or a target's name).
MAX_NAME_CHARS = 40


class ScenarioError(ValueError):
    """A scenario file or object is malformed; the one-line message names the field.

    Args:
        message: the message (``"<file>: <field>: <what is wrong>"`` for files).
        field: the offending field's path (e.g. ``targets[2].arm``), or None when
            the problem is the file itself (size, encoding, syntax).
    """

    def __init__(self, message: str, field: str | None = None) -> None:
        super().__init__(message)
        self.field = field


class _BoundedRepr(reprlib.Repr):
    """``reprlib`` with bounds suited to YAML values (bounded work for any input)."""

    def __init__(self) -> None:
        super().__init__()
        self.maxlevel, self.maxlist, self.maxtuple, self.maxdict = 3, 6, 6, 4
        self.maxset = self.maxfrozenset = 6
        self.maxstring = self.maxother = MAX_QUOTED_CHARS
        self.maxlong = 40

    def repr_int(self, x: int, level: int) -> str:
        if x.bit_length() > 128:  # repr() of a huge int is slow or refused (3.11 limit)
            return f"<a {int(x.bit_length() * math.log10(2)) + 1}-digit integer>"
        return super().repr_int(x, level)


_REPR = _BoundedRepr()


def quote_value(value: Any, limit: int = MAX_QUOTED_CHARS) -> str:
    """Return a ``repr``-like quotation of a value, at most ``limit`` characters.

    Strings longer than fit are cut and followed by their length; containers show
    their first items. The work is bounded whatever the value's size (a 50 MB
    string, an alias-expanded tree).

    Args:
        value: any value (typically from a YAML file).
        limit: the longest result, >= 20.
    """
    note = ""
    if isinstance(value, str) and len(value) > limit - 2:
        note = f" ({len(value)} chars)"
        text = repr(value[:limit])
    else:
        try:
            text = _REPR.repr(value)
        except Exception:  # a value whose repr fails: name its type only
            text = f"<{type(value).__name__}>"
    room = limit - len(note)
    if len(text) > room:
        text = text[: room - 1] + "…"
    return text + note


def display_path(path: Path | str, limit: int = 100) -> str:
    """Return a file path as given, cut to its last ``limit`` characters for messages."""
    text = str(path)
    return text if len(text) <= limit else "…" + text[-(limit - 1) :]


def cut_text(text: str, limit: int = MAX_QUOTED_CHARS) -> str:
    """Return ``text``, cut to ``limit`` characters (the last one ``…``) when longer."""
    return text if len(text) <= limit else text[: limit - 1] + "…"


def cut_name(name: str) -> str:
    """Return a name from a file (key, anchor, object name) cut to :data:`MAX_NAME_CHARS`."""
    return cut_text(name, MAX_NAME_CHARS)


def one_line(text: str, limit: int = MAX_QUOTED_CHARS) -> str:
    """Return ``text`` on one line (every run of whitespace one space), cut to ``limit``."""
    return cut_text(" ".join(text.split()), limit)


#: The C (libyaml) loader when PyYAML was built with it: fast, and its parser is iterative.
_LOADER = getattr(yaml, "CSafeLoader", yaml.SafeLoader)
#: Byte-order marks refused (longest first: the UTF-32-LE mark starts with UTF-16-LE's).
_FOREIGN_BOMS = (
    (codecs.BOM_UTF32_LE, "UTF-32"),
    (codecs.BOM_UTF32_BE, "UTF-32"),
    (codecs.BOM_UTF16_LE, "UTF-16"),
    (codecs.BOM_UTF16_BE, "UTF-16"),
)
_MUST_BE_UTF8 = "scenario files must be UTF-8"
#: Longest integer literal loaded (Python's default int-from-string limit is 4300 digits).
_MAX_INT_DIGITS = 4000


#: What a file that is not a regular file is, by its ``stat`` type.
_FILE_TYPES = (
    (stat.S_ISFIFO, "a FIFO (named pipe)"),
    (stat.S_ISCHR, "a character device"),
    (stat.S_ISBLK, "a block device"),
    (stat.S_ISSOCK, "a socket"),
)


def _check_regular(source: str, mode: int) -> None:
    """Refuses a folder, a FIFO, a device or a socket by its type (``st_mode``)."""
    if stat.S_ISDIR(mode):
        raise ScenarioError(f"{source}: is a folder, not a scenario file")
    if not stat.S_ISREG(mode):
        kind = next((name for test, name in _FILE_TYPES if test(mode)), "not a regular file")
        raise ScenarioError(f"{source}: is {kind}, not a scenario file (a regular file)")


def _size_error(source: str, size: int | None) -> ScenarioError:
    how = f"{size} bytes" if size is not None else "larger than that"
    return ScenarioError(
        f"{source}: the file is {how}; scenario files are limited to"
        f" {MAX_SCENARIO_BYTES} bytes (1 MiB)"
    )


def read_scenario_text(path: Path | str) -> str:
    """Read a scenario file's text, refusing what is not a small UTF-8 text file.

    Only a regular file is read: a folder, a FIFO, a device or a socket is refused by its
    type before it is opened, and opened without blocking and checked again (a file
    replaced in between); at most :data:`MAX_SCENARIO_BYTES` + 1 bytes are read (a
    larger file is refused from its size before reading). A UTF-8 byte-order mark is
    dropped.

    Args:
        path: the file.

    Returns:
        The decoded text.

    Raises:
        ScenarioError: one line naming the file: missing, a folder, a FIFO, device or
            socket, unreadable, too large, encoded as UTF-16/32, containing NUL bytes, or not valid
            UTF-8 (naming the byte and its line).
    """
    source = display_path(path)
    path = Path(path)
    try:
        info = path.stat()
        _check_regular(source, info.st_mode)
        if info.st_size > MAX_SCENARIO_BYTES:
            raise _size_error(source, info.st_size)
        # Non-blocking: a FIFO put in its place since the stat is opened without waiting
        # for a writer, then refused by the fstat.
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0))
        with os.fdopen(fd, "rb") as f:
            _check_regular(source, os.fstat(f.fileno()).st_mode)
            data = f.read(MAX_SCENARIO_BYTES + 1)
    except FileNotFoundError:
        raise ScenarioError(f"{source}: no such file") from None
    except NotADirectoryError:
        raise ScenarioError(f"{source}: no such file (a parent is not a folder)") from None
    except IsADirectoryError:
        raise ScenarioError(f"{source}: is a folder, not a scenario file") from None
    except OSError as e:
        raise ScenarioError(f"{source}: cannot read the file: {e.strerror}") from None
    if len(data) > MAX_SCENARIO_BYTES:
        raise _size_error(source, None)
    if data.startswith(codecs.BOM_UTF8):
        data = data[len(codecs.BOM_UTF8) :]
    for bom, name in _FOREIGN_BOMS:
        if data.startswith(bom):
            raise ScenarioError(
                f"{source}: is encoded as {name} (byte-order mark {bom.hex(' ').upper()});"
                f" {_MUST_BE_UTF8}"
            )
    nul = data.find(b"\x00")
    if nul >= 0:
        line = data.count(b"\n", 0, nul) + 1
        raise ScenarioError(
            f"{source}: contains a NUL byte (line {line}, byte offset {nul}): UTF-16/32"
            f" or a binary file?; {_MUST_BE_UTF8}"
        )
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as e:
        line = data.count(b"\n", 0, e.start) + 1
        raise ScenarioError(
            f"{source}: is not valid UTF-8: byte 0x{data[e.start]:02X} on line {line}"
            f" (byte offset {e.start}); {_MUST_BE_UTF8}"
        ) from None


def _yaml_error(source: str, e: Exception) -> ScenarioError:
    """One line for a PyYAML error: ``<file>:<line>:<col>: not valid YAML: <problem>``."""
    mark = getattr(e, "problem_mark", None)
    where = f"{source}:{mark.line + 1}:{mark.column + 1}" if mark is not None else source
    if isinstance(e, yaml.MarkedYAMLError):
        what = " ".join(str(part) for part in (e.context, e.problem) if part)
    elif isinstance(e, yaml.reader.ReaderError):
        code = ord(e.character) if isinstance(e.character, str) else int(e.character)
        where = f"{source}: byte offset {e.position}"
        what = f"character U+{code:04X} is not allowed in YAML"
    else:
        what = str(e)
    return ScenarioError(f"{where}: not valid YAML: {one_line(what, 120)}")


def _key_path(parent: str, key: str) -> str:
    key = cut_name(key)
    return f"{parent}.{key}" if parent else key


@dataclass(slots=True)
class _OpenCollection:
    """A mapping or sequence the event scan is inside of.

    Attributes:
        is_mapping: a mapping (else a sequence).
        path: its field path (``"<key>"`` for a collection used as a mapping key).
        nodes_before: the node count before it (its anchor's size is the difference).
        anchor: its anchor, or None.
        keys: the scalar keys seen so far (mappings), each with its line.
        expect_key: the next node is a key (mappings).
        key: the last key, ``"?"`` when it is not a scalar (mappings).
        index: the next item's index (sequences).
    """

    is_mapping: bool
    path: str
    nodes_before: int
    anchor: str | None
    keys: dict[str, int] = field(default_factory=dict)
    expect_key: bool = True
    key: str = "?"
    index: int = 0


class _EventScan:
    """The state of :func:`_check_yaml_events`' pass over the events of one text.

    Args:
        source: The file name for the messages.
    """

    def __init__(self, source: str) -> None:
        self.source = source
        self.nodes = 0
        self.anchors: dict[str, int] = {}  # finished anchor -> expanded node count
        self.open_anchors: set[str] = set()
        self.stack: list[_OpenCollection] = []
        self.documents = 0

    def event(self, event: yaml.Event) -> None:
        """Checks one event (in stream order)."""
        source = self.source
        line = event.start_mark.line + 1 if event.start_mark is not None else 0
        if isinstance(event, yaml.DocumentStartEvent):
            self.documents += 1
            if self.documents > 1:
                raise ScenarioError(
                    f"{source}:{line}: holds more than one YAML document ('---');"
                    " a scenario file is one document"
                )
            return
        if isinstance(event, yaml.CollectionEndEvent):
            done = self.stack.pop()
            if done.anchor is not None:
                self.anchors[done.anchor] = self.nodes - done.nodes_before
                self.open_anchors.discard(done.anchor)
            return
        if not isinstance(event, yaml.NodeEvent):
            return
        where = self._place(event, line)
        if isinstance(event, yaml.AliasEvent):
            self._alias(event.anchor, line)
        else:
            self._node(event, where, line)
        if self.nodes > MAX_YAML_NODES:
            where = cut_text(where or "the document", 60)
            raise ScenarioError(
                f"{source}:{line}: {where}: the document expands to more than"
                f" {MAX_YAML_NODES} YAML nodes (aliases counted expanded); refused"
                " before expanding it (an alias bomb?)",
                field=where,
            )

    def _place(self, event: yaml.NodeEvent, line: int) -> str:
        """The node's place: its field path, or ``"<key>"`` for a mapping key (checked
        against the mapping's earlier keys)."""
        if not self.stack:
            return ""
        top = self.stack[-1]
        if not top.is_mapping:
            path = f"{top.path}[{top.index}]"
            top.index += 1
            return path
        if not top.expect_key:
            top.expect_key = True
            return _key_path(top.path, top.key)
        top.expect_key = False
        key = event.value if isinstance(event, yaml.ScalarEvent) else None
        top.key = "?" if key is None else key
        if key is not None:
            if key in top.keys:
                key_path = _key_path(top.path, key)
                raise ScenarioError(
                    f"{self.source}:{line}: {key_path}: duplicate key"
                    f" (first on line {top.keys[key]})",
                    field=key_path,
                )
            top.keys[key] = line
        return "<key>"

    def _alias(self, anchor: str, line: int) -> None:
        """An alias counts as its anchored node's size; it must be defined and finished."""
        if anchor in self.open_anchors:
            raise ScenarioError(f"{self.source}:{line}: alias *{cut_name(anchor)} is recursive")
        if anchor not in self.anchors:
            raise ScenarioError(f"{self.source}:{line}: alias *{cut_name(anchor)} is not defined")
        self.nodes += self.anchors[anchor]

    def _node(self, event: yaml.NodeEvent, where: str, line: int) -> None:
        """A scalar or the start of a collection at ``where``."""
        source, anchor = self.source, event.anchor
        self.nodes += 1
        if anchor is not None and (anchor in self.anchors or anchor in self.open_anchors):
            raise ScenarioError(f"{source}:{line}: anchor &{cut_name(anchor)} is defined twice")
        if isinstance(event, yaml.ScalarEvent):
            if anchor is not None:
                self.anchors[anchor] = 1
            value = event.value
            if (
                len(value) > _MAX_INT_DIGITS
                and not event.style  # plain (None, or "" from libyaml)
                and value.lstrip("+-").replace("_", "").isdigit()
            ):  # Python refuses to convert it (and would take long to)
                raise ScenarioError(
                    f"{source}:{line}: {where}: a {len(value)}-digit integer"
                    f" (more than {_MAX_INT_DIGITS} digits)",
                    field=where,
                )
            return
        if len(self.stack) >= MAX_YAML_DEPTH:
            raise ScenarioError(f"{source}:{line}: YAML nested deeper than {MAX_YAML_DEPTH} levels")
        is_mapping = isinstance(event, yaml.MappingStartEvent)
        self.stack.append(_OpenCollection(is_mapping, where, self.nodes - 1, anchor))
        if anchor is not None:
            self.open_anchors.add(anchor)


def _check_yaml_events(text: str, source: str) -> None:
    """Check the YAML event stream before anything is built from it.

    One pass over the parser's events (no node or object is built, aliases are not
    expanded): at most one document, nesting at most :data:`MAX_YAML_DEPTH`, at most
    :data:`MAX_YAML_NODES` nodes counting every alias as the size of its anchored
    node, every alias defined and not inside its own anchor, no anchor defined twice,
    no duplicate mapping key.

    Raises:
        ScenarioError: naming the file, the line, and the field path where known.
    """
    scan = _EventScan(source)
    try:
        for event in yaml.parse(text, Loader=_LOADER):
            scan.event(event)
    except yaml.YAMLError as e:
        raise _yaml_error(source, e) from None


def load_yaml_tree(text: str, *, source: str = "<string>") -> Any:
    """Parse YAML text into plain data (dicts, lists, scalars) once it passed the scan.

    The text is refused when longer than :data:`MAX_SCENARIO_BYTES` and scanned
    (:func:`_check_yaml_events`) before PyYAML's safe loader builds anything.

    Args:
        text: the YAML document.
        source: a name for error messages (e.g. the file name).

    Returns:
        The document's data, or None for a document without content (empty, or
        only comments).

    Raises:
        ScenarioError: one line starting with ``source``: too long, or not valid or
            not safe YAML (see :func:`_check_yaml_events`).
    """
    if len(text) > MAX_SCENARIO_BYTES:
        raise _size_error(source, len(text.encode("utf-8", "surrogatepass")))
    _check_yaml_events(text, source)
    try:
        raw = yaml.load(text, Loader=_LOADER)
    except yaml.YAMLError as e:
        raise _yaml_error(source, e) from None
    except Exception as e:  # e.g. an integer beyond Python's digit limit
        raise ScenarioError(f"{source}: not valid YAML: {one_line(str(e), 120)}") from None
    return raw
