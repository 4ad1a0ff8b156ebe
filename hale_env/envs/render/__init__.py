"""Rendering of a hale-env episode: a sky chart of the three star sensors beside the history.

One frame (``Renderer.draw``) has three parts:

* **Sky chart** (left): the upper hemisphere in the aircraft's local horizon frame, in an
  azimuthal equidistant projection: the zenith at the centre, the horizon at the edge, the
  distance from the centre proportional to the zenith distance. North is up and **East is on
  the left**, as the sky looks to an observer lying on their back with their head to the South
  (the star-chart convention; the chart is a view *from below*). Drawn on it: the horizon, faint
  elevation rings at 30 and 60 deg, the minimum-elevation ring (dashed), each sensor's square
  field as its true projected outline (the four edges of the square, which are great-circle
  arcs, sampled and projected), labelled I, II, III with its limiting magnitude and coloured by
  state (green: on and clear; red: inside an exclusion zone, whether on or off; grey: off), the
  stars each sensor saw (sized by magnitude), the sun and the moon as discs (not to scale) with
  their exclusion circles (small circles of the exclusion radius on the sphere, projected; only
  the part above the horizon is shown, which includes the part that a body *below* the horizon
  pushes above it). A body below the horizon is not drawn; a corner note gives its elevation.
* **Field zooms** (middle): each sensor's field magnified, in the same projection and
  orientation as the chart, with the stars it saw; the background turns red when the field is
  excluded.
* **History** (right): the horizontal navigation error (log scale, m) against time in hours;
  below it the stars each sensor saw per decision step, the cost per step, and a strip of which
  sensors were on.

The renderer owns one :class:`matplotlib.figure.Figure` on the Agg canvas (never ``pyplot``), so
it works headless and inside subprocesses (``gymnasium.make_vec(..., "async")``). The artists are
made once and only their data change per frame; a frame of 1000 x 480 takes a few tens of ms.

For ``render_mode="human"`` :func:`show` (or :meth:`Renderer.show`) puts the frame in an
interactive matplotlib window when a GUI backend is available; headless, it writes the frame to
one PNG file in a temporary directory (overwritten at every call, so it always holds the latest
frame) and warns once with the path. It never raises.

Conventions of :class:`RenderState`: angles in radians except the fields named ``*_deg``;
azimuth from North toward East; elevation above the local horizontal (the ENU frame ``n`` of
the design notes). A history row ``i`` describes the decision step that *ends* at
``hist_t_s[i]`` (seconds from the start of the episode).
"""

from .figure import Renderer
from .geometry import COLORS, SENSOR_NAMES, az_el_roll_from_axes, exclusion_path, field_outline, project, small_circle
from .state import RenderState
from .viewer import HumanViewer, show

__all__ = ["RenderState", "Renderer", "HumanViewer", "show", "project", "field_outline", "small_circle",
           "exclusion_path", "az_el_roll_from_axes", "COLORS", "SENSOR_NAMES"]
