"""The HTML pages of the viewer, rendered from the template files of the package.

The templates are package data (``parallel_dyn/viewer/templates/``, listed in
pyproject.toml's ``[tool.setuptools.package-data]``), read with
:mod:`importlib.resources` so that they are found in a source tree, an installed
wheel or a zip alike:

- ``page.html``: the self-contained page of :func:`parallel_dyn.viewer.export.export_html`;
- ``live.html``: the page the live Meshcat server serves (:mod:`parallel_dyn.viewer.live`);
- ``head.html``: the start both pages share (the document head with the title and
  the style, and the Meshcat pane);
- ``style.css``: the layout and the legend box, shared by both pages;
- ``timing.js``, shared by both pages: ``#t=T`` in the URL freezes the animation at
  motion time T [s] (re-applied after every later scene message, since three.js
  writes an animated value only when it changed), and the legend's ``#pd-time`` line
  follows the animation. It reads the global ``PD`` = {t0 [s], speed}.

Template syntax, deliberately tiny: ``{{ name }}`` is replaced by a value (in one
pass: values are never scanned for placeholders), ``{# ... #}`` is a comment that is
not output (nor is the newline after it). Rendering refuses a missing or an unused
value, so a template and its caller cannot drift apart silently.
"""
from __future__ import annotations

import functools
import html
import re
from importlib import resources
from pathlib import Path

from ..errors import ViewerError
from .scene import meshcat

#: The template files of the package (``templates/<name>``).
TEMPLATES = ("page.html", "live.html", "head.html", "style.css", "timing.js")

_PLACEHOLDER = re.compile(r"\{\{ *([A-Za-z_][A-Za-z0-9_]*) *\}\}")
_COMMENT = re.compile(r"\{#.*?#\}\n?", re.S)


@functools.lru_cache(maxsize=None)
def template(name: str) -> str:
    """The text of a template file of the package.

    Raises:
        ViewerError: an unknown name, or a file missing from the installed package.
    """
    if name not in TEMPLATES:
        raise ViewerError(f"unknown viewer template '{name}'; templates: {', '.join(TEMPLATES)}")
    try:
        return resources.files(__package__).joinpath("templates", name).read_text(encoding="utf-8")
    except (OSError, ModuleNotFoundError) as exc:
        raise ViewerError(f"the viewer's template {name} is missing from the installed package "
                          f"({exc}); reinstall parallel-dyn") from None


def render(text: str, values: dict[str, str], *, name: str = "template") -> str:
    """Fill the ``{{ name }}`` placeholders of a template and drop its ``{# #}`` comments.

    Raises:
        ViewerError: a placeholder without a value, or a value without a placeholder.
    """
    text = _COMMENT.sub("", text)
    wanted = set(_PLACEHOLDER.findall(text))
    missing, unused = sorted(wanted - set(values)), sorted(set(values) - wanted)
    if missing or unused:
        raise ViewerError(f"viewer {name}: " + "; ".join(
            part for part in (f"no value for {missing}" if missing else "",
                              f"no placeholder for {unused}" if unused else "") if part))
    return _PLACEHOLDER.sub(lambda m: values[m.group(1)], text)


def standalone_page(*, title: str, legend_html: str, viewer_js: str, commands_json: str,
                    t0: float, speed: float) -> str:
    """The self-contained page: Meshcat's script, the scene commands, the legend.

    Args:
        title: page title (escaped here); legend_html: the legend fragment (already
            HTML); viewer_js: Meshcat's ``main.min.js``; commands_json: a JSON list of
            base64 Meshcat commands, played in order; t0: motion start [s]; speed:
            playback speed (motion s per playback s).
    """
    return render(template("page.html"), {
        "head": _head(title), "legend": legend_html,
        "viewer_js": viewer_js, "commands": commands_json, "t0": repr(float(t0)),
        "speed": repr(float(speed)), "timing": template("timing.js")}, name="page.html")


def live_page(*, title: str) -> str:
    """The live page (its legend comes from ``legend.json`` beside it); title escaped here."""
    return render(template("live.html"), {
        "head": _head(title), "timing": template("timing.js")}, name="live.html")


def _head(title: str) -> str:
    """``head.html`` filled in (title escaped here), without its last newline: the pages
    put ``{{ head }}`` on a line of its own."""
    text = render(template("head.html"), {"title": html.escape(title),
                                          "style": template("style.css")}, name="head.html")
    return text.removesuffix("\n")


def meshcat_script() -> Path:
    """Meshcat's browser script (``main.min.js``) in the installed meshcat package.

    Raises:
        ViewerError: meshcat is not installed, or its script is missing.
    """
    path = Path(meshcat().__file__).parent / "viewer" / "dist" / "main.min.js"
    if not path.is_file():
        raise ViewerError(f"meshcat's viewer script {path} is missing; reinstall meshcat")
    return path


def viewer_js() -> str:
    """The text of Meshcat's browser script (inlined into the self-contained page)."""
    path = meshcat_script()
    try:
        return path.read_text(encoding="utf-8")
    except OSError as exc:
        raise ViewerError(f"meshcat's viewer script is missing ({exc}); reinstall meshcat") from None
