"""The plan as a film: ``animation.gif`` (or ``animation.mp4`` when ffmpeg is on the PATH).

The 3D chain moves along the trajectory's samples: modules as cubes with their attitude (base
grey, side a blue, side b orange), the chain as a line through the module centres, and the
closest pair of modules that move relative to each other joined by a red line. The corner says
the time, the clearance, the pair and how far the base has turned. The film is drawn in the
inertial frame Σ_I (the module poses of the scene, :func:`smsrs_plan.planning.output.scenes.film_scene`:
the frames of Σ_b carried by the base's free-floating pose), so the satellite turns and drifts
on screen as it does in orbit. The axes are fixed over the whole motion (equal scale on x, y, z,
metres): the inertial axes at the origin, and the base frame's axes moving with the base.

How a frame is made (why: docs/design.md §5b; benchmarks/animation_time.py prints its cost):
what does not move (the legend, the titles, the inertial axes) is drawn by matplotlib once; the
view never changes, so every point of every frame is projected to the screen at once (numpy,
the projection matplotlib's 3D axes use); per frame the Agg canvas gets the saved background,
the cubes' faces in one path-collection call in the order mplot3d's depth sort gives (cubes far
to near, each cube's faces far to near), and the lines; the texts that move (module labels, the
corner) are written by Pillow with matplotlib's font files. The GIF has one palette, made from
the first and last frames (128 colours, no dithering); each frame is the background in those
colours with the boxes around what moves made again, and Pillow encodes the film once. An MP4
goes through matplotlib's FFMpegWriter.
"""

from __future__ import annotations

import functools
import math
import tempfile
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib import animation as mpl_animation
from matplotlib import rcParams
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import PolyCollection
from matplotlib.colors import to_rgba
from matplotlib.figure import Figure
from matplotlib.font_manager import FontProperties, findfont
from matplotlib.ft2font import FT2Font
from matplotlib.lines import Line2D
from matplotlib.patches import Patch
from matplotlib.path import Path as Polyline
from matplotlib.transforms import IdentityTransform
from PIL import Image, ImageDraw, ImageFont

from ...model.result import Result
from .figures import (
    AXIS_COLOUR,
    CUBE_FACES,
    SIDE_COLOUR,
    UNIT_CUBE_CORNERS,
    project,
    spread_labels,
)

__all__ = ["SIZE_PX", "DPI", "film", "warm_up"]

SIZE_PX = (800, 720)
DPI = 100
PALETTE_COLOURS = 128
CUBE_ALPHA = 0.45
LABEL_PT, CORNER_PT = 8, 10
LABEL_COLOUR, PAIR_COLOUR = "0.1", "tab:red"
CORNER_X_PX = 0.02 * SIZE_PX[0]  # the corner's text starts at figure x 0.02


@functools.lru_cache(maxsize=8)
def _pil_font(family: str, size_pt: float) -> ImageFont.FreeTypeFont:
    """Pillow's font of matplotlib's font file for ``family`` at ``size_pt`` (at :data:`DPI`)."""
    path = findfont(FontProperties(family=[family]))
    return ImageFont.truetype(path, size_pt * DPI / 72)


@functools.lru_cache(maxsize=8)
def _line_metrics(family: str, size_pt: float) -> tuple[float, float, float]:
    """(ascent, descent, line gap) in px of matplotlib's font for ``family``: the font's OS/2
    (else hhea) metrics, from which matplotlib's text layout spaces lines and aligns a text's
    box (``va="top"``, ``"center"``)."""
    font = FT2Font(findfont(FontProperties(family=[family])))
    head: Any = font.get_sfnt_table("head")
    scale = size_pt * DPI / 72 / head["unitsPerEm"]
    os2: Any = font.get_sfnt_table("OS/2")
    if os2 is not None:
        return (
            os2["sTypoAscender"] * scale,
            -os2["sTypoDescender"] * scale,
            os2["sTypoLineGap"] * scale,
        )
    hhea: Any = font.get_sfnt_table("hhea")
    return hhea["ascent"] * scale, -hhea["descent"] * scale, hhea["lineGap"] * scale


def _rgb(colour: str) -> tuple[int, int, int]:
    return tuple(round(255 * c) for c in to_rgba(colour)[:3])  # type: ignore[return-value]


class _Film:
    """The figure of the film with its static part drawn, and what is needed to draw a frame."""

    def __init__(self, scene: Result):
        self.scene = s = scene
        poses = s.poses
        fig = Figure(figsize=(SIZE_PX[0] / DPI, SIZE_PX[1] / DPI), dpi=DPI)
        self.canvas = FigureCanvasAgg(fig)
        ax: Any = fig.add_axes((0.0, 0.07, 1.0, 0.8), projection="3d")  # an Axes3D
        pts = poses[:, :, :3, 3].reshape(-1, 3)
        centre = (pts.max(axis=0) + pts.min(axis=0)) / 2
        half = (pts.max(axis=0) - pts.min(axis=0)).max() / 2 + 0.5
        for axis, c in zip("xyz", centre):
            getattr(ax, f"set_{axis}lim")(c - half, c + half)
        ax.set_box_aspect((1, 1, 1), zoom=1.75)
        ax.view_init(elev=22, azim=-60)
        # no panes, grid or tick labels (their text was most of a frame's drawing time): the
        # inertial axes (thin, dashed) and the base frame's (moving with the base), 1 m long,
        # give the orientation and the scale
        ax.set_axis_off()
        for k, (axis, colour) in enumerate(zip("xyz", AXIS_COLOUR)):
            tip = np.eye(3)[k]
            ax.plot(*np.c_[np.zeros(3), tip], color=colour, lw=0.8, ls="--")
            ax.text(*(1.12 * tip), f"{axis}_I", color=colour, fontsize=8, ha="center")
        fig.suptitle(s.title, fontsize=12, y=0.985)
        fig.text(0.98, 0.945, s.speed, fontsize=9, ha="right", va="top", color="0.3")
        fig.legend(
            handles=[
                Patch(facecolor=SIDE_COLOUR[side], alpha=0.5, edgecolor="0.15", label=label)
                for side, label in (("base", "base"), ("a", "side a"), ("b", "side b"))
            ]
            + [
                Line2D(
                    [],
                    [],
                    color=PAIR_COLOUR,
                    lw=2.2,
                    label="closest pair that moves relative to each other",
                ),
                Line2D([], [], color="0.3", lw=1.6, label="base frame axes, 1 m"),
                Line2D([], [], color="0.3", lw=0.8, ls="--", label="inertial axes"),
            ],
            loc="lower center",
            ncol=4,
            fontsize=8,
            frameon=False,
        )
        self.canvas.draw()  # everything that does not move, once
        self.background = self.canvas.copy_from_bbox(fig.bbox)
        self.background_rgb = Image.frombuffer(
            "RGBA", self.canvas.get_width_height(), self.canvas.buffer_rgba()
        ).convert("RGB")
        self.fig, self.ax = fig, ax
        self._project_all()
        self._styles()
        self._texts()

    def _project_all(self) -> None:
        """Screen positions (px, y up) and depths of every point of every frame, at once."""
        s, ax = self.scene, self.ax
        project(ax)  # the projection of the draw above (the view never changes)
        poses = np.asarray(s.poses)
        edges = np.asarray(s.edges_m)[None, :, None, None]
        corners = (
            np.einsum("fmij,cj->fmci", poses[:, :, :3, :3], UNIT_CUBE_CORNERS) * edges
            + poses[:, :, None, :3, 3]
        )  # (frames, modules, 8, 3), as cube_faces computes them
        T_base = np.asarray(s.T_base)
        o = T_base[:, :3, 3]
        base_tips = o[:, None, :] + T_base[:, :3, :3].transpose(0, 2, 1)  # (frames, 3 axes, 3)
        points = np.concatenate(
            [corners.reshape(len(poses), -1, 3), poses[:, :, :3, 3], o[:, None, :], base_tips],
            axis=1,
        )  # per frame: 8 corners per module, the module centres, the base origin, 3 tips
        xyz1 = np.concatenate([points, np.ones(points.shape[:-1] + (1,))], axis=-1)
        product = xyz1 @ ax.M.T
        projected = product[..., :3] / product[..., 3:]
        screen = ax.transData.transform(projected[..., :2].reshape(-1, 2)).reshape(
            *projected.shape[:-1], 2
        )
        n_mod = poses.shape[1]
        c = 8 * n_mod
        self.corner_px = screen[:, :c].reshape(len(poses), n_mod, 8, 2)
        self.corner_z = projected[:, :c, 2].reshape(len(poses), n_mod, 8)
        self.centre_px = screen[:, c : c + n_mod]
        self.origin_px = screen[:, c + n_mod]
        self.tips_px = screen[:, c + n_mod + 1 :]

    def _styles(self) -> None:
        """How the moving things are drawn: the graphics contexts and colours matplotlib's
        artists would give them (a Poly3DCollection's faces, Line2D's lines), clipped to the
        3D axes."""
        renderer = self.canvas.get_renderer()
        self.renderer = renderer

        def context(colour: str, width_pt: float, line: bool):
            gc = renderer.new_gc()
            gc.set_clip_rectangle(self.ax.bbox)
            gc.set_foreground(to_rgba(colour), isRGBA=True)
            gc.set_linewidth(width_pt)
            gc.set_antialiased(True)
            if line:  # Line2D's defaults (rcParams lines.solid_capstyle, solid_joinstyle)
                gc.set_capstyle(rcParams["lines.solid_capstyle"])
                gc.set_joinstyle(rcParams["lines.solid_joinstyle"])
            return gc

        # the cubes' faces, filled and stroked in turn as a collection's paths are; opaque edges
        # (mplot3d's alpha is the faces' alone)
        self.face_gc = context("0.15", 0.5, line=False)
        self.edge_rgba = to_rgba("0.15")
        self.face_rgba = np.array(
            [to_rgba(SIDE_COLOUR[side], CUBE_ALPHA) for side in self.scene.sides]
        )
        self.faces = PolyCollection([])  # holds the faces' paths (never drawn as an artist)
        self.line_gc = context("0.2", 1.2, line=True)
        self.gap_gc = context(PAIR_COLOUR, 2.6, line=True)
        self.axis_gcs = [context(colour, 1.6, line=True) for colour in AXIS_COLOUR]
        self.identity = IdentityTransform()

    def _texts(self) -> None:
        """Fonts, colours, where matplotlib's layout puts the baselines (px from the top), the
        module labels as masks (one per name), and the box the corner's lines stay in."""
        self.height = self.fig.bbox.height
        s = self.scene
        font = _pil_font("sans-serif", LABEL_PT)
        a, d, _ = _line_metrics("sans-serif", LABEL_PT)
        self.label_below_centre = (a - d) / 2  # one line, va="center": the box is a + d high
        self.labels = []
        for name in s.names:
            x0, y0, x1, y1 = font.getbbox(name, anchor="ls")
            mask = Image.new("L", (max(1, int(x1 - x0)), max(1, int(y1 - y0))))
            ImageDraw.Draw(mask).text((-x0, -y0), name, font=font, fill=255, anchor="ls")
            self.labels.append((mask, x0, y0))
        self.corner_font = _pil_font("monospace", CORNER_PT)
        a, d, gap = _line_metrics("monospace", CORNER_PT)
        a, d = a + gap / 2, d + gap / 2  # lines of a multi-line text: a + d apart
        top = self.height * (1 - 0.945)  # va="top" at figure y 0.945
        self.corner_baselines = [top + a + k * (a + d) for k in range(3)]
        self.colours = {c: _rgb(c) for c in (LABEL_COLOUR, PAIR_COLOUR)}
        boxes = [
            self.corner_font.getbbox(text, anchor="ls")
            for f in range(len(s.t_s))
            for text in self._corner_lines(f)
        ]
        x, pad = CORNER_X_PX, 3
        self.corner_box = _clip(
            (
                math.floor(x + min(b[0] for b in boxes)) - pad,
                math.floor(self.corner_baselines[0] + min(b[1] for b in boxes)) - pad,
                math.ceil(x + max(b[2] for b in boxes)) + pad,
                math.ceil(self.corner_baselines[-1] + max(b[3] for b in boxes)) + pad,
            )
        )

    def _corner_lines(self, f: int) -> tuple[str, str, str]:
        s = self.scene
        i, j = (int(v) for v in s.pair[f])
        return (
            f"t = {s.t_s[f]:5.2f} s",
            f"closest moving pair {s.names[i]}-{s.names[j]}: {s.clearance_m[f] * 1e3:7.1f} mm",
            f"base turned {s.turned_deg[f]:6.2f} deg",
        )

    def _draw_moving(self, f: int) -> tuple[int, int, int, int]:
        """Draw frame ``f``'s cubes and lines on the canvas (over the saved background); returns
        the box (left, top, right, bottom; image px) outside which nothing changed."""
        s, r = self.scene, self.renderer
        self.canvas.restore_region(self.background)
        # cubes far to near (a cube's depth is its nearest corner, as mplot3d's), each cube's
        # faces far to near by their mean depth, each filled then stroked, as a collection is
        z = self.corner_z[f]
        face_z = z[:, CUBE_FACES].mean(axis=-1)  # (modules, 6)
        cubes = np.argsort(z.min(axis=1), kind="stable")[::-1]
        faces = np.argsort(face_z[cubes], axis=1)[:, ::-1]  # per cube, as mplot3d sorts them
        self.faces.set_verts(
            self.corner_px[f][cubes[:, None, None], CUBE_FACES[faces]].reshape(-1, 4, 2)
        )
        r.draw_path_collection(
            self.face_gc,
            self.identity,
            self.faces.get_paths(),
            np.zeros((0, 3, 3)),
            np.zeros((1, 2)),
            self.identity,
            self.face_rgba[np.repeat(cubes, 6)],
            [self.edge_rgba],
            [self.face_gc.get_linewidth()],
            [(0, None)],
            [True],
            [None],
            "screen",
        )
        i, j = (int(v) for v in s.pair[f])
        lines = [
            (self.line_gc, self.centre_px[f, s.order]),
            (self.gap_gc, self.centre_px[f, [i, j]]),
        ] + [
            (gc, np.vstack([self.origin_px[f], self.tips_px[f, k]]))
            for k, gc in enumerate(self.axis_gcs)
        ]
        for gc, xy in lines:
            r.draw_path(gc, Polyline(xy), self.identity)
        pts = np.vstack(
            [
                self.corner_px[f].reshape(-1, 2),
                self.centre_px[f],
                self.origin_px[f : f + 1],
                self.tips_px[f],
            ]
        )
        pad = 6  # the widest line's half width with its projecting cap, and anti-aliasing
        return (
            math.floor(pts[:, 0].min()) - pad,
            math.floor(self.height - pts[:, 1].max()) - pad,
            math.ceil(pts[:, 0].max()) + pad,
            math.ceil(self.height - pts[:, 1].min()) + pad,
        )

    def _label_places(self, f: int) -> list[tuple[Image.Image, tuple[int, int], tuple]]:
        """(mask, top-left px, colour) of each module label: right of its module's centre,
        pushed apart on screen, vertically centred as matplotlib's va="center"."""
        s = self.scene
        pair = {int(v) for v in s.pair[f]}
        at = spread_labels(self.centre_px[f] + np.array([30.0, 0.0]), gap_px=(22.0, 12.0))
        out = []
        for k, (mask, x0, y0) in enumerate(self.labels):
            x, y = at[k]
            baseline = self.height - y + self.label_below_centre
            colour = self.colours[PAIR_COLOUR if k in pair else LABEL_COLOUR]
            out.append((mask, (round(x) + x0, round(baseline) + y0), colour))
        return out

    def _canvas_image(self, box: tuple[int, int, int, int]) -> Image.Image:
        canvas = self.canvas
        full = Image.frombuffer("RGBA", canvas.get_width_height(), canvas.buffer_rgba())
        return full.crop(box).convert("RGB")

    def _write(self, image: Image.Image, f: int, box, labels, corner: bool) -> None:
        """The moving texts of frame ``f`` on ``image``, the part ``box`` of the frame: the
        module ``labels`` and (``corner``) the corner's lines."""
        dx, dy = box[0], box[1]
        for mask, (x, y), colour in labels:
            image.paste(colour, (x - dx, y - dy), mask)
        if corner:
            draw = ImageDraw.Draw(image)
            for text, baseline in zip(self._corner_lines(f), self.corner_baselines):
                xy = (CORNER_X_PX - dx, baseline - dy)
                draw.text(xy, text, font=self.corner_font, fill=(0, 0, 0), anchor="ls")

    def frame(self, f: int) -> Image.Image:
        """Frame ``f`` as an RGB image."""
        self._draw_moving(f)
        box = (0, 0, *SIZE_PX)
        image = self._canvas_image(box)
        self._write(image, f, box, self._label_places(f), corner=True)
        return image

    def indexed(self, f: int, palette: Image.Image, background: Image.Image) -> Image.Image:
        """Frame ``f`` in the colours of ``palette`` (no dithering): ``background`` (the frame
        without what moves, in those colours) with the boxes where things move made again."""
        chain_box = self._draw_moving(f)
        labels = self._label_places(f)
        for mask, (x, y), _ in labels:
            chain_box = _union(chain_box, (x, y, x + mask.width, y + mask.height))
        out = background.copy()
        for box in (_clip(chain_box), self.corner_box):
            part = self._canvas_image(box)
            inside = [label for label in labels if _overlaps(box, label)]
            self._write(part, f, box, inside, corner=_meet(box, self.corner_box))
            out.paste(part.quantize(palette=palette, dither=Image.Dither.NONE), box[:2])
        return out


def _clip(box: tuple[int, int, int, int]) -> tuple[int, int, int, int]:
    return (max(0, box[0]), max(0, box[1]), min(SIZE_PX[0], box[2]), min(SIZE_PX[1], box[3]))


def _union(a, b):
    return (min(a[0], b[0]), min(a[1], b[1]), max(a[2], b[2]), max(a[3], b[3]))


def _meet(a, b) -> bool:
    return a[0] < b[2] and b[0] < a[2] and a[1] < b[3] and b[1] < a[3]


def _overlaps(box, label) -> bool:
    mask, (x, y), _ = label
    return _meet(box, (x, y, x + mask.width, y + mask.height))


def _palette(images: list[Image.Image]) -> Image.Image:
    """One palette for the whole film: :data:`PALETTE_COLOURS` colours of ``images`` side by
    side, by Pillow's fast octree (closer colours than median cut, in less time: §5b)."""
    montage = Image.new("RGB", (images[0].width, len(images) * images[0].height))
    for k, im in enumerate(images):
        montage.paste(im, (0, k * im.height))
    return montage.quantize(colors=PALETTE_COLOURS, method=Image.Quantize.FASTOCTREE)


def _gif(film: _Film, frames: list[int], fps: int) -> bytes:
    """The GIF: one palette from the first and last frames, every frame in it, one encoding."""
    palette = _palette([film.frame(frames[0]), film.frame(frames[-1])])
    background = film.background_rgb.quantize(palette=palette, dither=Image.Dither.NONE)
    images: dict[int, Image.Image] = {}
    for f in frames:  # the held last frame is the same image again
        if f not in images:
            images[f] = film.indexed(f, palette, background)
    sequence = [images[f] for f in frames]
    with tempfile.TemporaryDirectory(prefix="smsrs-plan-animation-") as tmp:
        path = Path(tmp) / "animation.gif"
        sequence[0].save(
            path,
            save_all=True,
            append_images=sequence[1:],
            duration=int(1000 / fps),
            loop=0,
            optimize=False,
        )
        return path.read_bytes()


class _Mp4Writer(mpl_animation.FFMpegWriter):
    """matplotlib's FFMpegWriter (H.264), fed the drawn frames (raw RGBA, its frame format)."""

    def __init__(self, *, film: _Film, **kwargs):
        super().__init__(codec="h264", extra_args=["-pix_fmt", "yuv420p"], **kwargs)
        self._film, self.frame_index = film, 0

    def grab_frame(self, **savefig_kwargs):
        self._proc.stdin.write(self._film.frame(self.frame_index).convert("RGBA").tobytes())


def _mp4(film: _Film, frames: list[int], fps: int) -> bytes:
    writer = _Mp4Writer(fps=fps, film=film)
    with tempfile.TemporaryDirectory(prefix="smsrs-plan-animation-") as tmp:
        path = Path(tmp) / "animation.mp4"
        with writer.saving(film.fig, str(path), DPI):
            for f in frames:
                writer.frame_index = f
                writer.grab_frame()
        return path.read_bytes()


def film(scene: Result, *, prefer_mp4: bool = True) -> tuple[str, bytes]:
    """``(file name, content)`` of the film of ``scene``
    (:func:`smsrs_plan.planning.output.scenes.film_scene`): ``animation.mp4`` with ffmpeg (and
    ``prefer_mp4``), else ``animation.gif``."""
    drawing = _Film(scene)
    if prefer_mp4 and mpl_animation.writers.is_available("ffmpeg"):
        return "animation.mp4", _mp4(drawing, scene.frames, scene.fps)
    return "animation.gif", _gif(drawing, scene.frames, scene.fps)


def warm_up() -> None:
    """Load what the first film and figure would load (fonts, text metrics): a drawer does it
    while the plan is computed."""
    for family, size in (("sans-serif", LABEL_PT), ("monospace", CORNER_PT)):
        _pil_font(family, size)
    fig = Figure(figsize=(2, 2), dpi=DPI)
    canvas = FigureCanvasAgg(fig)
    ax: Any = fig.add_subplot(projection="3d")
    ax.text(0, 0, 0, "x_I")
    fig.text(0.1, 0.1, "t = 0.00 s", family="monospace")
    fig.legend(handles=[Line2D([], [], label="base")])
    canvas.draw()
