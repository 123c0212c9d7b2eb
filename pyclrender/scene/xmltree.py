"""A small XML element tree that remembers line numbers, and Mitsuba's property values.

ElementTree drops line numbers; every Mitsuba error must name the line, so the tree is built
directly from :mod:`xml.parsers.expat` events, reading ``CurrentLineNumber`` at each start tag.
"""
from __future__ import annotations

import re
from dataclasses import dataclass, field
from xml.parsers import expat

import numpy as np

from . import transforms
from .errors import SceneError


@dataclass
class Node:
    """One XML element: tag, attributes, child elements, and the line of its start tag."""

    tag: str
    attrs: dict
    line: int
    children: list = field(default_factory=list)
    src: str = ""   # the file this element was read from (scenes may include others)

    def get(self, key: str, default=None):
        return self.attrs.get(key, default)


def parse_xml(text: str, source: str) -> Node:
    """The root element of ``text``; SceneError with the line on malformed XML."""
    parser = expat.ParserCreate()
    root = Node("#document", {}, 0)
    stack = [root]

    def start(tag, attrs):
        node = Node(tag, dict(attrs), parser.CurrentLineNumber, src=source)
        stack[-1].children.append(node)
        stack.append(node)

    def end(tag):
        stack.pop()

    parser.StartElementHandler, parser.EndElementHandler = start, end
    try:
        parser.Parse(text, True)
    except expat.ExpatError as exc:
        raise SceneError(f"{source}:{exc.lineno}: malformed XML ({expat.errors.messages[exc.code]})"
                         ) from None
    return root.children[0]


_PARAM = re.compile(r"\$([A-Za-z_][A-Za-z0-9_]*)")


def substitute(node: Node, params: dict, source: str) -> None:
    """Replace ``$name`` in every attribute value below ``node`` by ``params[name]``, in place."""
    for key, value in node.attrs.items():
        def repl(m, key=key):
            name = m.group(1)
            if name not in params:
                raise SceneError(f"{node.src or source}:{node.line}: <{node.tag} "
                                 f"{key}=\"{value}\">: "
                                 f"parameter ${name} has no <default> and no value given")
            return str(params[name])
        node.attrs[key] = _PARAM.sub(repl, value)
    for child in node.children:
        substitute(child, params, source)


def numbers(text: str, where: str) -> np.ndarray:
    """Numbers separated by commas and/or spaces, as Mitsuba writes them."""
    try:
        return np.array([float(t) for t in re.split(r"[,\s]+", text.strip()) if t], np.float64)
    except ValueError:
        raise SceneError(f"{where}: expected numbers, got {text!r}") from None


def _xyz(node: Node, where: str, default: float) -> np.ndarray:
    if "value" in node.attrs:
        v = numbers(node.attrs["value"], where)
        if v.size == 1:
            v = np.repeat(v, 3)
    else:
        v = np.array([float(node.get(k, default)) for k in "xyz"])
    if v.size != 3:
        raise SceneError(f"{where}: needs three components, got {v.size}")
    return v


def transform_value(node: Node, source: str) -> np.ndarray:
    """The 4x4 matrix of a ``<transform>`` element; its steps apply in document order."""
    steps = []
    for c in node.children:
        where = f"{source}:{c.line}: <{c.tag}>"
        try:
            if c.tag == "translate":
                steps.append(transforms.translate(_xyz(c, where, 0.0)))
            elif c.tag == "scale":
                steps.append(transforms.scale(_xyz(c, where, 1.0)))
            elif c.tag == "rotate":
                axis = _xyz(c, where, 0.0)
                steps.append(transforms.rotate(axis, float(c.get("angle", 0.0))))
            elif c.tag == "matrix":
                steps.append(transforms.matrix(numbers(c.get("value", ""), where)))
            elif c.tag == "lookat":
                steps.append(transforms.look_at(numbers(c.get("origin", ""), where),
                                                numbers(c.get("target", ""), where),
                                                numbers(c.get("up", "0 1 0"), where)))
            else:
                raise SceneError(f"{where}: unsupported element <{c.tag}> in a transform "
                                 f"(translate, rotate, scale, matrix, lookat)")
        except SceneError:
            raise
        except ValueError as exc:
            raise SceneError(f"{where}: {exc}") from None
    return transforms.compose(*steps)


def property_value(node: Node, source: str):
    """The value of a property element (float, integer, boolean, string, rgb, spectrum, ...)."""
    source = node.src or source
    where = f"{source}:{node.line}: <{node.tag} name=\"{node.get('name')}\">"
    tag, value = node.tag, node.get("value", "")
    if tag == "float":
        v = numbers(value, where)
        if v.size != 1:
            raise SceneError(f"{where}: expected one number, got {value!r}")
        return float(v[0])
    if tag == "integer":
        try:
            return int(value)
        except ValueError:
            raise SceneError(f"{where}: expected an integer, got {value!r}") from None
    if tag == "boolean":
        if value.lower() not in ("true", "false"):
            raise SceneError(f"{where}: expected true or false, got {value!r}")
        return value.lower() == "true"
    if tag == "string":
        return value
    if tag in ("rgb", "spectrum"):
        if tag == "spectrum" and ":" in value:
            raise SceneError(f"{where}: wavelength-sampled spectra are unsupported; use rgb")
        v = numbers(value, where)
        if v.size == 1:
            v = np.repeat(v, 3)
        if v.size != 3:
            raise SceneError(f"{where}: expected 1 or 3 numbers, got {value!r}")
        return v
    if tag in ("point", "vector"):
        return _xyz(node, where, 0.0)
    if tag == "transform":
        return transform_value(node, source)
    raise SceneError(f"{where}: unsupported element <{tag}>")
