"""Rendering: live frames of the env and episode figures (matplotlib, Agg, no pyplot state).

Modules: :mod:`~nfair_env.render.frames` (live frames), :mod:`~nfair_env.render.figures` (episode
figures), :mod:`~nfair_env.render.common` (what both share: display units, colours, LoS, trails).

Live frames (what ``env.render()`` uses)
    :func:`render_frame` draws the current traffic into an ``(H, W, 3)`` uint8 array of
    ``env.config.render_size`` = (H, W): a **top view** (x-y) with the workspace outline,
    heading-oriented aircraft triangles coloured per slot (numbered 1..N for N <= 12), goals
    as crosses with goal-heading arrows, recent trails (from the recorded history, which the
    env keeps whenever a render mode is set), protected-zone circles of radius ``sep_h``, and
    a **side view** (x-z) with the protected zones as 2 sep_h x 2 sep_v rectangles. Aircraft
    in loss of separation (horizontal distance < max(sep_h) of the pair *and* |dz| < max(sep_v))
    are drawn with a red zone; finished aircraft are greyed and lose their zone. The title
    gives the scenario, time, flying/arrived/collided counts and the number of LoS pairs.

    It draws with :class:`matplotlib.figure.Figure` + ``FigureCanvasAgg`` directly (never
    pyplot, never touching the global backend). One Figure per env is built on the first
    call and cached (a :class:`weakref.WeakKeyDictionary` keyed by the env); it is drawn in
    full once, and later frames restore that background and redraw only the moving artists
    (blitting). Trails are a few NaN-broken polylines per aircraft (fading in 5 age bands).
    Measured (2-core CPU shared with other jobs, 640x480, matplotlib 3.11, after 500 steps so
    the 400-row trails are full): ``paper5`` (5 aircraft) ~14-16 ms per frame, ``head_on_atc``
    ~11-12 ms, ``random`` with 40 aircraft ~25-27 ms. The first frame of an env builds the
    figure (~0.1-0.15 s; ~0.5 s for the first one in a process: imports and font cache).

    :func:`show_frame` shows such a frame in a pyplot window (``render_mode="human"``); under a
    non-interactive backend (Agg, headless) it only draws the figure.

Episode figures
    :func:`plot_episode` writes the three figures of the seed paper's figures 5-7 (3D paths;
    u and omega vs t; w vs t) from ``env.history``; :func:`plot_top_view` writes a 2D top view
    of a whole episode. Both write PNGs atomically (temporary file in the target folder, then
    :func:`os.replace`).

Units
    Everything is drawn in display units chosen from ``scenario.units``
    (:func:`display_units`): "normalised" keeps the paper's frame ("length units",
    "time units"); "si" shows x/y in NM, z in flight levels (FL, 100 ft), t in s, u in kt,
    w in fpm and omega in deg/s. Conversion is for display only.
"""

from .common import TRAIL_ROWS, DisplayUnits, display_units, los_flags
from .common import _slot_colours as _slot_colours  # the slot colours (tests compare against them)
from .figures import _runs as _runs  # the plotted row ranges (tested)
from .figures import plot_episode, plot_top_view
from .frames import _CACHE as _CACHE  # the per-env figure cache (tested)
from .frames import render_frame, show_frame

__all__ = [
    "DisplayUnits",
    "display_units",
    "render_frame",
    "show_frame",
    "plot_episode",
    "plot_top_view",
    "los_flags",
    "TRAIL_ROWS",
]
