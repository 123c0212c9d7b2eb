"""The file-level part of Mitsuba 3 XML: ``<default>``, ``$name``, ``<include>`` and ``<path>``.

Parameters given by the caller (the command line's ``-D name=value``) win over a file's
``<default>``s; an included file sees the parameters of the file that includes it and adds its own
defaults for names still unset. ``<include filename>`` splices the included ``<scene>``'s children
in its place (or the single object it holds). ``<path value>`` adds a folder, relative to its file,
to the folders that relative file names are looked up in, after the file's own folder.
"""
from __future__ import annotations

from pathlib import Path
from typing import Optional

from .errors import SceneError
from .xmltree import Node, parse_xml, substitute

_MAX_DEPTH = 16


class FileResolver:
    """Looks relative file names up beside the file that names them, then in ``<path>`` folders."""

    def __init__(self):
        self.bases: dict = {}     # source name -> folder of that file
        self.search: list = []

    def base(self, node: Node) -> Path:
        return self.bases.get(node.src, Path.cwd())

    def resolve(self, name: str, node: Node) -> Path:
        """The first existing candidate for ``name``, else the one beside ``node``'s file."""
        p = Path(name)
        if p.is_absolute():
            return p
        first = self.base(node) / p
        for folder in [self.base(node)] + self.search:
            if (folder / p).exists():
                return folder / p
        return first


def _defaults(root: Node, params: dict) -> None:
    for c in root.children:
        if c.tag == "default":
            if "name" not in c.attrs or "value" not in c.attrs:
                raise SceneError(f"{c.src}:{c.line}: <default> needs name and value")
            params.setdefault(c.attrs["name"], c.attrs["value"])


def expand(root: Node, params: dict, files: FileResolver, stack: tuple = ()) -> Node:
    """``root`` (read from one file) with defaults applied, ``$name``s replaced, includes spliced.

    ``params`` is not changed; ``stack`` holds the files being included, to refuse a cycle.
    """
    params = dict(params)
    _defaults(root, params)
    substitute(root, params, root.src)
    _splice(root, params, files, stack + (root.src,))
    return root


def _splice(node: Node, params: dict, files: FileResolver, stack: tuple) -> None:
    out = []
    for c in node.children:
        if c.tag == "path":
            if "value" not in c.attrs:
                raise SceneError(f"{c.src}:{c.line}: <path> needs a value")
            files.search.append(files.resolve(c.attrs["value"], c))
        elif c.tag == "include":
            out.extend(_include(c, params, files, stack))
        else:
            _splice(c, params, files, stack)
            out.append(c)
    node.children = out


def _include(node: Node, params: dict, files: FileResolver, stack: tuple) -> list:
    where = f"{node.src}:{node.line}: <include>"
    if "filename" not in node.attrs:
        raise SceneError(f"{where}: needs a filename")
    path = files.resolve(node.attrs["filename"], node)
    if not path.is_file():
        raise SceneError(f"{where}: filename {node.attrs['filename']!r}: file not found "
                         f"(looked beside {files.base(node)} and in {len(files.search)} "
                         f"<path> folders)")
    src = str(path)
    if src in stack or len(stack) > _MAX_DEPTH:
        raise SceneError(f"{where}: {src} includes itself (through {' -> '.join(stack)})")
    root = parse_file(path, files)
    expand(root, params, files, stack)
    if root.tag == "scene":
        return [c for c in root.children if c.tag != "default"]
    return [root]


def parse_file(path: Path, files: Optional[FileResolver] = None) -> Node:
    """The root element of the XML file ``path``, its folder recorded for relative names."""
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError as exc:
        raise SceneError(f"{path}: not UTF-8 text (byte {exc.start})") from None
    if files is not None:
        files.bases[str(path)] = path.resolve().parent
    return parse_xml(text, str(path))
