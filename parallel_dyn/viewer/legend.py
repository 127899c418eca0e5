"""The legend of a view: chains and their colours, arrow scales, the motion and its time."""
from __future__ import annotations

import html
from dataclasses import dataclass, field

from .arrows import ArrowScale
from .colors import color_name
from .options import DEFAULT_SPEED


@dataclass
class Legend:
    """What a view shows: chains and their colours, arrow scales, the motion.

    Attributes:
        robot: robot name; chains: (label, rgb) per drawn chain;
        arrows: the arrow kinds drawn; motion: a line about the motion (or '');
        t0, speed: motion start [s] and playback speed (motion s per playback s).
    """

    robot: str
    chains: list[tuple[str, tuple]]
    arrows: list[ArrowScale] = field(default_factory=list)
    motion: str = ""
    t0: float = 0.0
    speed: float = DEFAULT_SPEED

    @property
    def force_scale(self) -> float | None:
        """Force arrow scale [m/N], or None when no force arrows are drawn."""
        return next((a.scale for a in self.arrows if a.kind == "force"), None)

    @property
    def torque_scale(self) -> float | None:
        """Curved torque arrow scale [deg/(N*m)], or None when none are drawn."""
        return next((a.scale for a in self.arrows if a.kind == "torque"), None)

    def lines(self) -> list[str]:
        """The legend as text lines (for a terminal)."""
        out = [f"robot {self.robot}"]
        out += [f"  {color_name(rgb)}: {label}" for label, rgb in self.chains]
        if self.motion:
            out.append(f"  {self.motion}")
        out += [f"  {color_name(a.rgb)} arrows: {a.describe()}" for a in self.arrows]
        return out

    def html(self) -> str:
        """The legend as an HTML fragment (escaped); ``#pd-time`` shows the motion time."""
        def swatch(rgb):
            r, g, b = (int(round(255 * c)) for c in rgb[:3])
            return f'<span class="pd-sw" style="background:rgb({r},{g},{b})"></span>'
        rows = [f"<b>{html.escape(self.robot)}</b>"]
        rows += [f"{swatch(rgb)}{html.escape(label)}" for label, rgb in self.chains]
        rows += [f"{swatch(a.rgb)}&#x2192; {html.escape(a.describe())}" for a in self.arrows]
        if self.motion:
            rows.append(html.escape(self.motion))
            rows.append('<span id="pd-time"></span>')
        return "<br>".join(rows)
