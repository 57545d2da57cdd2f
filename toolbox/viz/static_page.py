"""A meshcat scene written to one self-contained HTML page, without a server.

``meshcat.Visualizer`` talks to a ``window`` that sends each command to a ZMQ server; its
``static_html()`` asks that server for the page.  :class:`StaticWindow` is a window that
keeps the scene itself (the same tree semantics as the server: an object replaces the
node's object and properties, a transform replaces the transform, a delete drops the
subtree) so a page can be written without starting a server or opening ports.  The page
inlines meshcat's viewer JavaScript and decodes the commands synchronously, so it needs
no network and fetches nothing.
"""

from __future__ import annotations

import base64
import html
from pathlib import Path

import msgpack
import umsgpack

__all__ = ["StaticWindow", "static_visualizer", "write_page", "viewer_javascript",
           "page_commands"]


def viewer_javascript() -> str:
    """Source of meshcat's bundled viewer (``main.min.js``)."""
    import meshcat

    return (Path(meshcat.__file__).parent / "viewer" / "dist" / "main.min.js").read_text(
        encoding="utf-8")


def _ext(obj):
    """meshcat packs numpy arrays as umsgpack extension objects."""
    if isinstance(obj, umsgpack.Ext):
        return msgpack.ExtType(obj.type, obj.data)
    if hasattr(obj, "item"):  # numpy scalars
        return obj.item()
    raise TypeError(f"cannot pack {type(obj).__name__} into a meshcat command")


class _Node:
    __slots__ = ("children", "object", "properties", "transform")

    def __init__(self) -> None:
        self.children: dict[str, _Node] = {}
        self.object: bytes | None = None
        self.properties: list[bytes] = []
        self.transform: bytes | None = None


class StaticWindow:
    """A meshcat window that records the scene instead of sending it.

    Parameters
    ----------
    single_precision : bool
        Pack floats as 32-bit (what WebGL uses anyway): halves the size of animations.
    """

    web_url = None  # no server

    def __init__(self, single_precision: bool = True) -> None:
        self._root = _Node()
        self._animation: bytes | None = None
        self._single = single_precision

    def _pack(self, data: dict) -> bytes:
        # msgpack's C packer: umsgpack (what meshcat uses) takes seconds on a long animation
        return msgpack.packb(data, use_single_float=self._single, default=_ext)

    def _node(self, path: str, create: bool = True) -> _Node | None:
        node = self._root
        for part in (p for p in path.split("/") if p):
            if part not in node.children:
                if not create:
                    return None
                node.children[part] = _Node()
            node = node.children[part]
        return node

    def send(self, command) -> None:
        """Record one meshcat command (the ``window.send`` of ``meshcat.Visualizer``)."""
        data = command.lower()
        kind, path = data["type"], data.get("path", "")
        if kind == "set_animation":
            self._animation = self._pack(data)
        elif kind == "delete":
            parts = [p for p in path.split("/") if p]
            parent = self._node("/".join(parts[:-1]), create=False) if parts else None
            if parts and parent is not None:
                parent.children.pop(parts[-1], None)
            elif not parts:
                self._root = _Node()
        else:
            node = self._node(path)
            packed = self._pack(data)
            if kind == "set_object":
                node.object, node.properties = packed, []
            elif kind == "set_transform":
                node.transform = packed
            elif kind == "set_property":
                node.properties.append(packed)
            else:
                raise ValueError(f"meshcat command {kind!r} cannot be recorded in a page")

    def commands(self) -> list[bytes]:
        """The packed commands that rebuild the scene, in order (animation last)."""
        out: list[bytes] = []

        def walk(node: _Node) -> None:
            if node.object is not None:
                out.append(node.object)
            out.extend(node.properties)
            if node.transform is not None:
                out.append(node.transform)
            for child in node.children.values():
                walk(child)

        walk(self._root)
        if self._animation is not None:
            out.append(self._animation)
        return out

    def get_scene(self, title: str = "MeshCat", overlay_html: str = "",
                  script: str = "") -> str:
        """The page (``Visualizer.static_html()`` calls this with no arguments)."""
        return page_html(self.commands(), title, overlay_html, script)

    def close(self) -> None:
        """Nothing to close (no server)."""


def static_visualizer(single_precision: bool = True):
    """A ``meshcat.Visualizer`` recording into a :class:`StaticWindow` (``vis.window``)."""
    import meshcat

    return meshcat.Visualizer(window=StaticWindow(single_precision))


_TEMPLATE = """<!DOCTYPE html>
<html>
<head>
<meta charset="utf-8">
<title>{title}</title>
<style>
body {{ margin: 0; }}
#meshcat-pane {{ width: 100vw; height: 100vh; overflow: hidden; }}
#overlay {{ position: absolute; left: 8px; top: 8px; font: 13px sans-serif; color: #222;
  background: rgba(255, 255, 255, 0.85); padding: 6px 8px; border-radius: 4px;
  pointer-events: none; }}
</style>
</head>
<body>
<div id="meshcat-pane"></div>
<div id="overlay">{overlay}</div>
<script>
{viewer_js}
</script>
<script>
var viewer = new MeshCat.Viewer(document.getElementById("meshcat-pane"));
var scene_commands = [
{commands}
];
(function () {{
  for (var k = 0; k < scene_commands.length; k++) {{
    var text = atob(scene_commands[k]);
    var bytes = new Uint8Array(text.length);
    for (var i = 0; i < text.length; i++) bytes[i] = text.charCodeAt(i);
    viewer.handle_command_bytearray(bytes);
  }}
  scene_commands = null;
}})();
{script}
</script>
</body>
</html>
"""


def page_html(commands: list[bytes], title: str = "MeshCat", overlay_html: str = "",
              script: str = "") -> str:
    """One HTML page: meshcat's viewer inlined, then ``commands`` (packed meshcat
    commands) applied in order; ``overlay_html`` is shown in a box at the top left and
    ``script`` runs after the scene is built (``viewer`` is the meshcat viewer)."""
    encoded = ",\n".join(f'"{base64.b64encode(c).decode("ascii")}"' for c in commands)
    if "</script" in script.lower():
        raise ValueError("the page script must not contain '</script'")
    return _TEMPLATE.format(title=html.escape(title), overlay=overlay_html,
                            viewer_js=viewer_javascript(), commands=encoded, script=script)


def write_page(vis, path: str | Path, title: str = "MeshCat", overlay_html: str = "",
               script: str = "") -> Path:
    """Write the scene recorded by ``vis`` (from :func:`static_visualizer`) to ``path``.

    Returns the path written.
    """
    window = vis.window
    if not isinstance(window, StaticWindow):
        raise TypeError("write_page needs a visualizer from static_visualizer()")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(window.get_scene(title, overlay_html, script), encoding="utf-8")
    return path


def page_commands(page: str) -> list[dict]:
    """The meshcat commands of a page written by :func:`write_page`, decoded (for checks).

    Numpy arrays of meshes stay as ``msgpack.ExtType``.
    """
    start = page.index("var scene_commands = [") + len("var scene_commands = [")
    body = page[start:page.index("];", start)]
    return [msgpack.unpackb(base64.b64decode(item.strip().strip('"')), raw=False)
            for item in body.split(",") if item.strip()]
