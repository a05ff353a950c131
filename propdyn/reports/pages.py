"""Each report page drawn once: one Agg renderer paints the PNG and hands every drawing
primitive, scaled from pixels to points, to the PDF page's renderer as well (pages with
images or rasterized artists, campaign heat maps, get matplotlib's own PDF pass instead).

Saving a figure to PNG and then to a PDF page draws it twice: every artist, tick, text
layout and transform is computed again for the PDF, which was about a third of a report's
time. Here the figure is drawn once; the PDF still gets vector paths and text (the same
calls matplotlib's own PDF backend receives, at the same positions in points), only the
work above the renderer is shared. One renderer serves every page (all pages have one
size), so matplotlib's text-metrics cache, keyed by renderer, is reused across pages.

The Agg side is untouched, so the PNG is the one `Figure.savefig` writes; the PDF side
differs from `PdfPages.savefig` only in where its numbers come from (pixels x 72/dpi).
"""

from __future__ import annotations

import importlib.util
import os
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Iterable

import numpy as np


def _defer_font_subsetting() -> None:
    """matplotlib's PDF backend imports fontTools.subset (0.15-0.3 s) when it is imported;
    it uses it only to embed TrueType (pdf.fonttype 42) subsets, never for the Type 3 fonts
    of these reports. Imported lazily (importlib.util.LazyLoader): loaded on first use."""
    if "fontTools.subset" in sys.modules or "matplotlib.backends.backend_pdf" in sys.modules:
        return
    import fontTools

    spec = importlib.util.find_spec("fontTools.subset")
    if spec is None or spec.loader is None:
        return
    spec.loader = importlib.util.LazyLoader(spec.loader)
    module = importlib.util.module_from_spec(spec)
    sys.modules["fontTools.subset"] = module
    spec.loader.exec_module(module)
    fontTools.subset = module  # `from fontTools import subset` finds it without loading it


_defer_font_subsetting()

import matplotlib as mpl  # noqa: E402
from matplotlib.backends.backend_agg import RendererAgg  # noqa: E402
from matplotlib.backends.backend_mixed import MixedModeRenderer  # noqa: E402
from matplotlib.backends.backend_pdf import PdfFile, RendererPdf  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402
from matplotlib.transforms import Affine2D, Bbox, TransformedPath  # noqa: E402


class PageRenderer(RendererAgg):
    """An Agg renderer that also draws on a PDF page (`page`, None: PNG only)."""

    page: RendererPdf | None = None
    _FORWARDED = ("draw_markers", "draw_path_collection", "draw_quad_mesh", "draw_image",
                  "draw_gouraud_triangles")

    def __init__(self, width: float, height: float, dpi: float):
        self._points = 72.0 / dpi
        self._to_points = Affine2D().scale(self._points)
        self._clips: dict[int, tuple[object, object]] = {}
        super().__init__(width, height, dpi)

    def _update_methods(self) -> None:
        # Agg binds these C methods per instance (and again around agg filters): wrap them
        super()._update_methods()
        self._agg = {name: getattr(self, name) for name in self._FORWARDED}
        for name in self._FORWARDED:
            setattr(self, name, getattr(self, f"_both_{name}"))

    def start_page(self, page: RendererPdf | None) -> None:
        self.clear()
        self.page = page
        self._clips = {}

    # -- the PDF side's graphics context: the same, clip boxes and paths in points ---------
    def _pdf_gc(self, gc):
        pdf_gc = self.page.new_gc()
        pdf_gc.copy_properties(gc)
        # The PDF renderer compares clips by identity to avoid re-clipping: one scaled
        # object per source object per page.
        rect = gc.get_clip_rectangle()
        if rect is not None:
            pdf_gc.set_clip_rectangle(self._scaled(rect, lambda r: Bbox(
                r.get_points() * self._points)))
        if gc._clippath is not None:
            pdf_gc._clippath = self._scaled(gc._clippath, self._scaled_path)
        return pdf_gc

    def _scaled_path(self, clip: TransformedPath) -> TransformedPath:
        path, affine = clip.get_transformed_path_and_affine()
        return TransformedPath(path, affine + self._to_points)

    def _scaled(self, source, make):
        key = id(source)
        found = self._clips.get(key)
        if found is None or found[0] is not source:
            found = self._clips[key] = (source, make(source))
        return found[1]

    # -- every primitive, on both --------------------------------------------------------------
    def draw_path(self, gc, path, transform, rgbFace=None):
        super().draw_path(gc, path, transform, rgbFace)
        if self.page is not None:
            self.page.draw_path(self._pdf_gc(gc), path, transform + self._to_points, rgbFace)

    def _both_draw_markers(self, gc, marker_path, marker_trans, path, trans, rgbFace=None):
        self._agg["draw_markers"](gc, marker_path, marker_trans, path, trans, rgbFace)
        if self.page is not None:
            self.page.draw_markers(self._pdf_gc(gc), marker_path,
                                   marker_trans + self._to_points, path,
                                   trans + self._to_points, rgbFace)

    def _both_draw_path_collection(self, gc, master_transform, paths, all_transforms,
                                   offsets, offset_trans, *rest, **kwargs):
        self._agg["draw_path_collection"](gc, master_transform, paths, all_transforms,
                                          offsets, offset_trans, *rest, **kwargs)
        if self.page is not None:
            # point = offset_trans(offset) + master(all_i(vertex)), all in pixels: scaling
            # both the master and the offset transform scales the whole.
            self.page.draw_path_collection(self._pdf_gc(gc), master_transform + self._to_points,
                                           paths, all_transforms, offsets,
                                           offset_trans + self._to_points, *rest, **kwargs)

    def _both_draw_quad_mesh(self, gc, master_transform, mesh_width, mesh_height,
                             coordinates, offsets, offset_trans, *rest, **kwargs):
        self._agg["draw_quad_mesh"](gc, master_transform, mesh_width, mesh_height,
                                    coordinates, offsets, offset_trans, *rest, **kwargs)
        if self.page is not None:
            self.page.draw_quad_mesh(self._pdf_gc(gc), master_transform + self._to_points,
                                     mesh_width, mesh_height, coordinates, offsets,
                                     offset_trans + self._to_points, *rest, **kwargs)

    def _both_draw_gouraud_triangles(self, gc, triangles, colors, transform):
        self._agg["draw_gouraud_triangles"](gc, triangles, colors, transform)
        if self.page is not None:
            self.page.draw_gouraud_triangles(self._pdf_gc(gc), triangles, colors,
                                             transform + self._to_points)

    def _both_draw_image(self, gc, x, y, image, transform=None):
        # Agg resamples images to its pixel grid (option_scale_image is False): the PDF
        # embeds that raster at the page's dpi, like a rasterized artist.
        self._agg["draw_image"](gc, x, y, image, *([] if transform is None else [transform]))
        if self.page is not None:
            self.page.draw_image(self._pdf_gc(gc), x * self._points, y * self._points, image)

    def draw_text(self, gc, x, y, s, prop, angle, ismath=False, mtext=None):
        super().draw_text(gc, x, y, s, prop, angle, ismath=ismath, mtext=mtext)
        if self.page is not None:  # Agg's text y runs downwards (flipy), the PDF's upwards
            self.page.draw_text(self._pdf_gc(gc), x * self._points,
                                (self.height - y) * self._points, s, prop, angle,
                                ismath=ismath, mtext=mtext)

    def draw_tex(self, gc, x, y, s, prop, angle, *, mtext=None):
        super().draw_tex(gc, x, y, s, prop, angle, mtext=mtext)
        if self.page is not None:
            self.page.draw_tex(self._pdf_gc(gc), x * self._points,
                               (self.height - y) * self._points, s, prop, angle, mtext=mtext)


Page = tuple[Figure, "Path | None", bool]  # (figure, its PNG or None, whether in the PDF)


def save_pages(pages: Iterable, pdf_path: str | os.PathLike, metadata: dict, png_kwargs: dict,
               workers: int | None = None) -> list[bool]:
    """Draw each (figure, png_path or None, in_pdf) once: the PNG (at the figure's dpi) and,
    when in_pdf, the next page of `pdf_path`, in order. The figures must share one size. An
    item may be a callable that makes that tuple (or None: no such page), called in the
    process that draws it. Returns, per item, whether it made a page.

    `workers` 2 (the default where a second CPU, fork and no other thread are there): a forked
    process draws some of the pages too (reports/parallel_pages.py); the PDF is still one
    file, its pages in order, written by this process."""
    pages = list(pages)
    if workers is None:
        workers = default_workers(len(pages))
    if workers > 1:
        from propdyn.reports.parallel_pages import save_pages_forked

        return save_pages_forked(pages, pdf_path, metadata, png_kwargs)
    writer = PdfWriter(pdf_path, metadata, png_kwargs)
    try:
        made = [writer.draw(index, make_page(page)) for index, page in enumerate(pages)]
        writer.finish()
    finally:
        writer.close()
    return made


def make_page(page) -> Page | None:
    return page() if callable(page) else page


def default_workers(count: int) -> int:
    """2 where drawing in a forked process helps and is safe: two pages or more, a second CPU
    for this process, os.fork, and no other thread (a fork copies only the calling thread:
    locks another one holds would stay locked in the child)."""
    import threading

    if count < 2 or not hasattr(os, "fork") or threading.active_count() != 1:
        return 1
    try:
        cpus = len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        cpus = os.cpu_count() or 1
    return 2 if cpus >= 2 else 1


def renderer_for(renderer: "PageRenderer | None", figure: Figure) -> "PageRenderer":
    """`renderer` again if it has the figure's size and dpi, else a new one."""
    width, height = figure.bbox.size
    if renderer is None or (renderer.width, renderer.height, renderer.dpi) != (
            width, height, figure.dpi):
        renderer = PageRenderer(width, height, figure.dpi)
    return renderer


def encode_png(encoder: ThreadPoolExecutor, renderer: "PageRenderer", png, dpi: float,
               png_kwargs: dict):
    """The renderer's page written to `png` by the encoder's thread (a copy of the pixels:
    the renderer paints the next page meanwhile)."""
    return encoder.submit(mpl.image.imsave, png, np.array(renderer.buffer_rgba()),
                          format="png", origin="upper", dpi=dpi, pil_kwargs=png_kwargs)


class PdfWriter:
    """The PDF file, the page renderer and the PNG encoder of one process that draws pages;
    pages may be drawn out of order (`draw(index, ...)`): the PDF lists them by index."""

    def __init__(self, pdf_path, metadata: dict, png_kwargs: dict):
        self.pdf = PdfFile(pdf_path, metadata=metadata)
        self.png_kwargs = png_kwargs
        self.renderer: PageRenderer | None = None
        # PNG encoding (zlib, without the GIL) overlaps the drawing of the next page
        self.encoder = ThreadPoolExecutor(max_workers=1)
        self.encoded = []
        self.page_refs: dict[int, object] = {}

    def draw(self, index: int, page: Page | None, in_pdf: bool | None = None) -> bool:
        """Draw a page: its PNG, and its PDF page unless in_pdf is False (None: as the
        page says)."""
        if page is None:
            return False
        figure, png, page_in_pdf = page
        in_pdf = page_in_pdf if in_pdf is None else in_pdf
        width_in, height_in = figure.get_size_inches()
        renderer = self.renderer_for(figure)
        shared = in_pdf and not needs_raster(figure)
        pdf_page = None
        if shared:
            pdf_page = self.new_page(index, width_in, height_in, figure.dpi)
        renderer.start_page(pdf_page)
        figure.draw(renderer)
        if pdf_page is not None:
            self.end_page(pdf_page)
        renderer.page = None
        if png is not None:
            self.encode_png(renderer, png, figure.dpi)
        if in_pdf and not shared:
            _pdf_pass(figure, self.pdf, width_in, height_in)
            self.page_refs[index] = self.pdf.pageList[-1]  # the page _pdf_pass began
        return True

    def renderer_for(self, figure: Figure) -> "PageRenderer":
        self.renderer = renderer_for(self.renderer, figure)
        return self.renderer

    def new_page(self, index: int, width_in: float, height_in: float, dpi: float) -> RendererPdf:
        self.pdf.newPage(width_in, height_in)
        self.page_refs[index] = self.pdf.pageList[-1]
        return RendererPdf(self.pdf, dpi, height_in, width_in)

    def end_page(self, page: RendererPdf) -> None:
        page.finalize()
        self.pdf.endStream()

    def encode_png(self, renderer: "PageRenderer", png, dpi: float) -> None:
        self.encoded.append(encode_png(self.encoder, renderer, png, dpi, self.png_kwargs))

    def finish(self) -> None:
        """The pages in index order, the file's end; raises an error of a PNG's encoding."""
        self.pdf.pageList[:] = [self.page_refs[index] for index in sorted(self.page_refs)]
        self.pdf.finalize()
        self.wait_for_pngs()

    def wait_for_pngs(self) -> None:
        for done in self.encoded:
            done.result()

    def close(self) -> None:
        self.encoder.shutdown(wait=True)
        self.pdf.close()


def needs_raster(figure: Figure) -> bool:
    """Images and rasterized artists (a colour bar's solids): the PDF backend rasterizes
    them itself, at its own resolution, which the forwarding above does not do."""
    return bool(figure.images) or any(
        axes.images or any(child.get_rasterized() for child in axes.get_children())
        for axes in figure.axes)


def _pdf_pass(figure: Figure, pdf: PdfFile, width_in: float, height_in: float) -> None:
    """The next page of `pdf` drawn as `PdfPages.savefig` draws it (FigureCanvasPdf.print_pdf:
    at 72 dpi, through a MixedModeRenderer for the rasterized parts)."""
    dpi = figure.dpi
    pdf.newPage(width_in, height_in)
    figure.dpi = 72  # PDF points
    try:
        renderer = MixedModeRenderer(figure, width_in, height_in, dpi,
                                     RendererPdf(pdf, dpi, height_in, width_in))
        figure.draw(renderer)
        renderer.finalize()
    finally:
        figure.dpi = dpi
        pdf.endStream()
