"""``render_mode="human"``: a window where a GUI backend is available, else the latest frame in one
PNG file in a temporary directory (a warning once, with its path); never raises."""

from __future__ import annotations

import os
import sys
import tempfile
import warnings

import numpy as np



def _gui_backend_available() -> bool:
    """True if an interactive matplotlib backend can open a window here (imports pyplot)."""
    if sys.platform.startswith("linux") and not (
        os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")
    ):
        return False
    try:
        import matplotlib.pyplot as plt

        backend = plt.get_backend().lower()
    except Exception:
        return False
    try:
        from matplotlib.backends import BackendFilter, backend_registry

        interactive = {b.lower() for b in backend_registry.list_builtin(BackendFilter.INTERACTIVE)}
    except Exception:  # matplotlib < 3.9
        import matplotlib.rcsetup as rcsetup

        interactive = {b.lower() for b in getattr(rcsetup, "interactive_bk", [])}
    interactive -= {"nbagg", "webagg"}
    return backend in interactive


class HumanViewer:
    """Shows frames in a matplotlib window; headless, writes them to a PNG and warns once.

    The PNG is one file in a temporary directory, overwritten at every call so that it always
    holds the latest frame. Nothing here raises: a failing window falls back to the PNG, and a
    failing PNG write is reported by one warning.
    """

    def __init__(self):
        self._mode = None  # None (not yet decided) | "gui" | "png"
        self._plt = None
        self._fig = None
        self._im = None
        self.png_path = None
        self._warned = False

    def _warn(self, msg):
        if not self._warned:
            self._warned = True
            warnings.warn(msg, RuntimeWarning, stacklevel=4)

    def _open_window(self, frame):
        import matplotlib.pyplot as plt

        self._plt = plt
        h, w = frame.shape[:2]
        self._fig = plt.figure("hale-env", figsize=(w / 100.0, h / 100.0), dpi=100)
        ax = self._fig.add_axes([0, 0, 1, 1])
        ax.set_axis_off()
        self._im = ax.imshow(frame, interpolation="nearest")
        self._fig.show()

    def _show_gui(self, frame):
        plt = self._plt
        if self._fig is None or not plt.fignum_exists(self._fig.number):
            self._open_window(frame)
        else:
            self._im.set_data(frame)
        self._fig.canvas.draw_idle()
        self._fig.canvas.start_event_loop(0.001)

    def _show_png(self, frame):
        if self.png_path is None:
            self.png_path = os.path.join(tempfile.mkdtemp(prefix="hale_env_render_"), "frame.png")
            self._warn(f"hale_env: no GUI backend for render_mode='human'; writing the frames to "
                       f"{self.png_path} (overwritten each call)")
        from PIL import Image

        Image.fromarray(np.ascontiguousarray(frame, dtype=np.uint8)).save(
            self.png_path, compress_level=1
        )

    def show(self, frame: np.ndarray) -> None:
        try:
            frame = np.asarray(frame)
            if frame.ndim != 3 or frame.shape[2] not in (3, 4) or frame.size == 0:
                self._warn(f"hale_env: show() wants an (H, W, 3) image, got shape {frame.shape}")
                return
            if frame.dtype != np.uint8:
                frame = np.clip(np.nan_to_num(frame), 0, 255).astype(np.uint8)
            if self._mode is None:
                self._mode = "gui" if _gui_backend_available() else "png"
                if self._mode == "gui":
                    try:
                        self._open_window(frame)
                    except Exception as exc:
                        self._warn(f"hale_env: could not open a window ({exc!r}); "
                                   "falling back to PNG")
                        self._mode = "png"
            if self._mode == "gui":
                try:
                    self._show_gui(frame)
                    return
                except Exception as exc:
                    self._warn(f"hale_env: display failed ({exc!r}); falling back to PNG")
                    self._mode = "png"
            if self._mode == "png":
                self._show_png(frame)
        except Exception as exc:  # never crash the episode for a display problem
            self._warn(f"hale_env: cannot show the frame ({exc!r})")

    def close(self) -> None:
        try:
            if self._fig is not None and self._plt is not None:
                self._plt.close(self._fig)
        except Exception:
            pass
        self._fig = None
        self._im = None


_default_viewer: HumanViewer | None = None


def show(frame: np.ndarray) -> None:
    """Display a frame for render_mode="human" with a module-wide :class:`HumanViewer`."""
    global _default_viewer
    if _default_viewer is None:
        _default_viewer = HumanViewer()
    _default_viewer.show(frame)


__all__ = ["HumanViewer", "show"]
