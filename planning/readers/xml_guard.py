"""The safety pass over SVG bytes, before the SVG parser sees them.

svgelements parses with the standard library's ElementTree and inlines every ``<use>`` by
recursion, so on its own a hostile document could expand entities (billion laughs), recurse
until the interpreter's stack is exhausted (deep nesting, ``<use>`` cycles) or multiply a few
elements into billions (``<use>`` of a group of ``<use>`` of ...). This pass reads the document
once with defusedxml (DTDs, entity declarations and external entities refused) into a small
table of elements, then computes, without expanding anything, how many elements and how deep
the document becomes once every ``<use>`` is inlined; anything over the limits is refused with a
specific error. References outside the document (``href`` to a file or URL, CSS ``@import`` or
``url(...)`` of another resource) are refused too: nothing outside the bytes is ever read.
"""

from __future__ import annotations

import io
import re
import sys
from dataclasses import dataclass, field
from xml.etree.ElementTree import ParseError

import defusedxml.ElementTree as safe_et
from defusedxml import DefusedXmlException

from planning.errors import (
    DrawingTooDeepError,
    ExternalReferenceError,
    ForbiddenMarkupError,
    InvalidOptionsError,
    TooManyElementsError,
    UnreadableDrawingError,
)

_HREFS = ("{http://www.w3.org/1999/xlink}href", "href")
"""Reference attributes; when both are given ``href`` wins, as in svgelements."""
_EXTERNAL_URL = re.compile(r"url\(\s*['\"]?\s*(?!#)[^)\s]", re.IGNORECASE)
_IMPORT = re.compile(r"@import", re.IGNORECASE)


@dataclass
class _Table:
    """Elements in document order: tag (namespace removed), children, ``<use>`` target id."""

    tags: list[str] = field(default_factory=list)
    children: list[list[int]] = field(default_factory=list)
    use_target: list[str | None] = field(default_factory=list)
    ids: dict[str, int] = field(default_factory=dict)


def _local(tag: str) -> str:
    return tag.rsplit("}", 1)[-1]


def _check_references(elem, index: int) -> str | None:
    """The element's internal href target id (``#id`` -> ``id``), or None; raises on external."""
    target = None
    for name in _HREFS:
        value = elem.attrib.get(name)
        if value is None:
            continue
        value = value.strip()
        if value.startswith("#"):
            target = value[1:]
        elif not value.startswith("data:"):
            raise ExternalReferenceError(
                f"element {index} <{_local(elem.tag)}> refers to {value[:80]!r} outside the document; "
                "only references inside the SVG (#id) are followed: embed or convert that content"
            )
    for name, value in elem.attrib.items():
        if "url(" in value.lower() and _EXTERNAL_URL.search(value):
            raise ExternalReferenceError(
                f"element {index} <{_local(elem.tag)}> attribute {_local(name)!r} refers to a resource "
                f"outside the document ({value[:80]!r}); only url(#id) is allowed"
            )
    return target


def _read_table(data: bytes, max_elements: int, max_depth: int) -> _Table:
    table = _Table()
    stack: list[int] = []
    try:
        events = safe_et.iterparse(io.BytesIO(data), events=("start", "end"), forbid_dtd=True)
        for event, elem in events:
            if event == "end":
                if _local(elem.tag) == "style" and elem.text and (
                    _IMPORT.search(elem.text) or _EXTERNAL_URL.search(elem.text)
                ):
                    raise ExternalReferenceError(
                        "a <style> block imports or refers to a resource outside the document "
                        "(@import or url(...)); only url(#id) is allowed"
                    )
                stack.pop()
                continue
            index = len(table.tags)
            if index >= max_elements:
                raise TooManyElementsError(
                    f"the SVG has more than {max_elements:,} elements; simplify it or raise max_elements"
                )
            if len(stack) >= max_depth:
                raise DrawingTooDeepError(
                    f"the SVG nests elements more than {max_depth} levels deep; flatten its groups"
                )
            table.tags.append(_local(elem.tag))
            table.children.append([])
            table.use_target.append(_check_references(elem, index) if table.tags[-1] == "use" else None)
            if table.tags[-1] != "use":
                _check_references(elem, index)
            elem_id = elem.attrib.get("id")
            if elem_id is not None:
                table.ids[elem_id] = index  # the last element with an id wins, as in svgelements
            if stack:
                table.children[stack[-1]].append(index)
            stack.append(index)
    except DefusedXmlException as exc:
        raise ForbiddenMarkupError(
            f"the SVG declares a DTD or XML entities ({type(exc).__name__}); they are never expanded: "
            "export the SVG without a DOCTYPE"
        ) from None
    except ParseError as exc:
        raise UnreadableDrawingError(f"the SVG is not well-formed XML: {exc}") from None
    if not table.tags or table.tags[0] != "svg":
        raise UnreadableDrawingError(
            f"the document's root element is <{table.tags[0] if table.tags else ''}>, not <svg>"
        )
    return table


def check_svg(data: bytes, max_elements: int, max_depth: int) -> int:
    """Refuse SVG bytes that are unsafe to parse; return the element count once expanded.

    Raises:
        UnreadableDrawingError: not well-formed XML, or the root is not ``<svg>``.
        ForbiddenMarkupError: a DTD or entity declaration.
        ExternalReferenceError: an href, url() or @import outside the document.
        DrawingTooDeepError: nesting deeper than ``max_depth`` (``<use>`` inlined; cycles too).
        TooManyElementsError: more than ``max_elements`` elements once ``<use>`` is inlined.
    """
    table = _read_table(data, max_elements, max_depth)
    memo: dict[int, tuple[int, int]] = {}
    active: set[int] = set()

    def expand(index: int, level: int) -> tuple[int, int]:
        """(elements, depth) of ``index`` with every ``<use>`` inlined; ``level``: its own depth."""
        if level > max_depth:
            raise DrawingTooDeepError(
                f"with <use> references inlined the SVG nests more than {max_depth} levels deep"
            )
        if index in memo:
            size, depth = memo[index]
            if level + depth > max_depth:
                raise DrawingTooDeepError(
                    f"with <use> references inlined the SVG nests more than {max_depth} levels deep"
                )
            return size, depth
        if index in active:
            raise DrawingTooDeepError(f"<use> references form a cycle through element {index}")
        active.add(index)
        size, depth = 1, 0
        refs = list(table.children[index])
        target = table.use_target[index]
        if target is not None and target in table.ids:
            refs.append(table.ids[target])
        for child in refs:
            child_size, child_depth = expand(child, level + 1)
            size += child_size
            depth = max(depth, child_depth + 1)
            if size > max_elements:
                raise TooManyElementsError(
                    f"with <use> references inlined the SVG has more than {max_elements:,} elements; "
                    "simplify it or raise max_elements"
                )
        active.discard(index)
        memo[index] = (size, depth)
        return size, depth

    if max_depth * 3 + 50 > sys.getrecursionlimit():
        raise InvalidOptionsError(f"max_depth {max_depth} is over what the SVG parser's recursion allows")
    return expand(0, 0)[0]
