"""Report pages drawn by two processes: this one and a forked worker (the PDF stays one file,
written here).

Both take the next page from one queue (a pipe holding every page's index), so the work
divides itself whatever the pages cost. The worker makes its page, draws it once (the PNG,
written by the worker) and records what its renderer hands the PDF page (`PageRecorder`:
every drawing call with plain arrays instead of artists and transform trees); the record
comes back through a second pipe and is replayed here on the real PDF page, in the page's
place. Making and drawing a page (ticks, text layout, lines) is most of a report's time; the
replay is only the PDF backend's part.

What the user sees is the same as with one process: PNG files, and one PDF whose pages are
in order. Errors are the same too: a page the worker could not finish (an exception, a
crash, a signal) is drawn here again, where an error raises as it would have. A signal or an
error here kills the worker and waits for it before anything else, so that no file is written
after the caller removes a partial report (cli/outputs.py report_or_none).
"""

from __future__ import annotations

import os
import pickle
import queue
import signal
import struct
import threading

import numpy as np
from matplotlib.backend_bases import GraphicsContextBase
from matplotlib.transforms import Affine2D, Bbox, TransformedPath

from propdyn.reports.pages import (
    PdfWriter, encode_png, make_page, needs_raster, renderer_for,
)

# the graphics context's state that GraphicsContextBase.copy_properties copies, less clips
GC_FIELDS = ("_alpha", "_forced_alpha", "_antialiased", "_capstyle", "_dashes", "_joinstyle",
             "_linestyle", "_linewidth", "_rgb", "_hatch", "_hatch_color", "_hatch_linewidth",
             "_url", "_gid", "_snap", "_sketch")
INDEX = struct.Struct("<i")
LENGTH = struct.Struct("<Q")
MAX_PAGES = 65536 // INDEX.size  # every index fits in the pipe's buffer before the fork


class Frozen:
    """A transform as it is at the call: its matrix (or a frozen copy if not affine)."""

    __slots__ = ("value",)

    def __init__(self, transform):
        self.value = (np.array(transform.get_matrix()) if transform.is_affine
                      else transform.frozen())

    def thaw(self):
        return Affine2D(self.value) if isinstance(self.value, np.ndarray) else self.value


class TextOptions:
    """What RendererPdf.draw_text reads from the Text artist (mtext)."""

    __slots__ = ("features", "language")

    def __init__(self, mtext):
        self.features = mtext.get_fontfeatures() if mtext is not None else None
        self.language = mtext.get_language() if mtext is not None else None

    def get_fontfeatures(self):
        return self.features

    def get_language(self):
        return self.language


class PageRecorder:
    """Stands in for a RendererPdf page in the worker (PageRenderer.page): each call kept
    with its graphics context's state, transforms as matrices, clips numbered (the PDF
    renderer re-clips when a clip object changes, so one object per clip, as here)."""

    def __init__(self):
        self.calls: list[tuple] = []
        self.clips: list[tuple] = []
        self._clip_numbers: dict[int, tuple[object, int]] = {}

    def new_gc(self) -> GraphicsContextBase:
        return GraphicsContextBase()

    def _clip(self, clip, make) -> int | None:
        if clip is None:
            return None
        found = self._clip_numbers.get(id(clip))
        if found is None or found[0] is not clip:
            found = self._clip_numbers[id(clip)] = (clip, len(self.clips))
            self.clips.append(make(clip))
        return found[1]

    def _record(self, name: str, gc, args: tuple, kwargs: dict | None = None) -> None:
        state = tuple(getattr(gc, field) for field in GC_FIELDS)
        rect = self._clip(gc._cliprect, lambda box: ("rect", np.array(box.get_points())))
        path = self._clip(gc._clippath, lambda clip: ("path", *_frozen_path(clip)))
        self.calls.append((name, state, rect, path, args, kwargs or {}))

    def draw_path(self, gc, path, transform, rgbFace=None):
        self._record("draw_path", gc, (path, Frozen(transform), rgbFace))

    def draw_markers(self, gc, marker_path, marker_trans, path, trans, rgbFace=None):
        self._record("draw_markers", gc, (marker_path, Frozen(marker_trans), path,
                                          Frozen(trans), rgbFace))

    def draw_path_collection(self, gc, master_transform, paths, all_transforms, offsets,
                             offset_trans, *rest, **kwargs):
        self._record("draw_path_collection", gc, (
            Frozen(master_transform), list(paths), np.array(all_transforms),
            np.array(offsets), Frozen(offset_trans), *rest), kwargs)

    def draw_quad_mesh(self, gc, master_transform, mesh_width, mesh_height, coordinates,
                       offsets, offset_trans, *rest, **kwargs):
        self._record("draw_quad_mesh", gc, (Frozen(master_transform), mesh_width, mesh_height,
                                            np.array(coordinates), np.array(offsets),
                                            Frozen(offset_trans), *rest), kwargs)

    def draw_gouraud_triangles(self, gc, triangles, colors, transform):
        self._record("draw_gouraud_triangles", gc, (np.array(triangles), np.array(colors),
                                                    Frozen(transform)))

    def draw_image(self, gc, x, y, image):
        self._record("draw_image", gc, (x, y, np.array(image)))

    def draw_text(self, gc, x, y, s, prop, angle, ismath=False, mtext=None):
        self._record("draw_text", gc, (x, y, s, prop.copy(), angle),
                     {"ismath": ismath, "mtext": TextOptions(mtext)})

    def draw_tex(self, gc, x, y, s, prop, angle, *, mtext=None):
        self._record("draw_tex", gc, (x, y, s, prop.copy(), angle),
                     {"mtext": TextOptions(mtext)})

    def record(self) -> tuple[list, list]:
        return self.calls, self.clips


def _frozen_path(clip: TransformedPath):
    path, affine = clip.get_transformed_path_and_affine()
    return path, np.array(affine.get_matrix())


def replay(writer: PdfWriter, index: int, size: tuple[float, float, float], record) -> None:
    """Draw a worker's record on page `index` of the writer's PDF."""
    calls, clips = record
    page = writer.new_page(index, *size)
    clip_objects = [Bbox(clip[1]) if clip[0] == "rect"
                    else TransformedPath(clip[1], Affine2D(clip[2])) for clip in clips]
    for name, state, rect, path, args, kwargs in calls:
        gc = page.new_gc()
        for field, value in zip(GC_FIELDS, state):
            setattr(gc, field, value)
        gc._cliprect = None if rect is None else clip_objects[rect]
        gc._clippath = None if path is None else clip_objects[path]
        getattr(page, name)(gc, *[arg.thaw() if isinstance(arg, Frozen) else arg
                                  for arg in args], **kwargs)
    writer.end_page(page)


# -- the two processes ---------------------------------------------------------------------------
def save_pages_forked(pages: list, pdf_path, metadata: dict, png_kwargs: dict) -> list[bool]:
    """pages.save_pages with a forked worker drawing some of the pages."""
    if len(pages) > MAX_PAGES:
        from propdyn.reports.pages import save_pages

        return save_pages(pages, pdf_path, metadata, png_kwargs, workers=1)
    made: list[bool | None] = [None] * len(pages)
    writer = PdfWriter(pdf_path, metadata, png_kwargs)  # before the fork: no thread yet
    jobs_read, jobs_write = os.pipe()
    results_read, results_write = os.pipe()
    os.write(jobs_write, b"".join(INDEX.pack(index) for index in range(len(pages))))
    os.close(jobs_write)  # each process reads indices until the pipe is empty
    pid = os.fork()
    if pid == 0:  # the worker: never returns
        os.close(results_read)
        _worker(pages, jobs_read, results_write, png_kwargs)
    os.close(results_write)
    child = _Child(pid, results_read)
    png_only: set[int] = set()
    try:
        while (index := _take(jobs_read)) is not None:
            made[index] = writer.draw(index, make_page(pages[index]))
            child.handle_ready(writer, made, png_only)
        child.handle_rest(writer, made, png_only)
        child.reap()
        for index in range(len(pages)):  # the pages the worker left (an error: raised here)
            if made[index] is None:
                made[index] = writer.draw(index, make_page(pages[index]))
        for index in sorted(png_only):
            writer.draw(index, make_page(pages[index]), in_pdf=False)
        writer.finish()
    finally:
        child.stop()
        os.close(jobs_read)
        writer.close()
    return [bool(flag) for flag in made]


def _take(jobs: int) -> int | None:
    data = os.read(jobs, INDEX.size)  # a pipe hands each reader whole 4-byte records
    return INDEX.unpack(data)[0] if len(data) == INDEX.size else None


class _Child:
    """The worker seen from here: a thread reads its messages into a queue."""

    def __init__(self, pid: int, results: int):
        self.pid, self.results = pid, results
        self.messages: queue.Queue = queue.Queue()
        self.finished = False  # its last message (or the end of the pipe) seen
        self.reaped = False
        self.reader = threading.Thread(target=self._read, daemon=True)
        self.reader.start()

    def _read(self) -> None:
        try:
            while True:
                head = _read_exactly(self.results, LENGTH.size)
                if head is None:
                    break
                body = _read_exactly(self.results, LENGTH.unpack(head)[0])
                if body is None:
                    break
                self.messages.put(pickle.loads(body))
        except Exception:  # a truncated message: the worker died; its pages are redrawn
            pass
        finally:
            self.messages.put(None)

    def handle_ready(self, writer, made, png_only) -> None:
        while not self.finished:
            try:
                message = self.messages.get_nowait()
            except queue.Empty:
                return
            self._handle(message, writer, made, png_only)

    def handle_rest(self, writer, made, png_only) -> None:
        while not self.finished:
            try:  # a timeout: signals are handled meanwhile
                message = self.messages.get(timeout=0.2)
            except queue.Empty:
                continue
            self._handle(message, writer, made, png_only)

    def _handle(self, message, writer, made, png_only) -> None:
        if message is None or message[0] == "done":
            self.finished = True
            return
        kind, index, *rest = message
        if kind == "page":
            size, record = rest
            if record is not None:
                replay(writer, index, size, record)
            made[index] = True
        elif kind == "none":
            made[index] = False
        elif kind == "png":  # its encoding failed there: again here, where an error raises
            png_only.add(index)
        # "redo" (an image page, for the PDF backend's own pass; an error there): made stays
        # None, so the page is drawn here

    def reap(self) -> None:
        if not self.reaped:
            os.waitpid(self.pid, 0)
            self.reaped = True

    def stop(self) -> None:
        """Killed and waited for (an error or a signal here): it writes nothing after this."""
        if not self.reaped:
            try:
                os.kill(self.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
            self.reap()
        self.reader.join(timeout=1.0)
        os.close(self.results)


def _read_exactly(fd: int, size: int) -> bytes | None:
    chunks, left = [], size
    while left:
        chunk = os.read(fd, min(left, 1 << 20))
        if not chunk:
            return None
        chunks.append(chunk)
        left -= len(chunk)
    return b"".join(chunks)


def _worker(pages: list, jobs: int, results: int, png_kwargs: dict) -> None:
    """The forked process: pages from the queue until it is empty, each one's PNG written and
    its PDF record sent; then os._exit (nothing of the parent's runs here: no atexit, no
    buffered output written twice)."""
    code = 0
    try:
        signal.signal(signal.SIGINT, signal.SIG_DFL)  # a Ctrl-C or a kill ends it at once
        signal.signal(signal.SIGTERM, signal.SIG_DFL)
        writer = _WorkerPages(results, png_kwargs)
        while (index := _take(jobs)) is not None:
            try:
                writer.draw(index, pages[index])
            except BaseException:  # the parent draws it again and raises the error
                writer.send(("redo", index))
                break
        writer.finish()
    except BaseException:  # the parent redraws whatever it did not receive
        code = 1
    finally:
        os._exit(code)


class _WorkerPages:
    def __init__(self, results: int, png_kwargs: dict):
        from concurrent.futures import ThreadPoolExecutor

        self.results = results
        self.png_kwargs = png_kwargs
        self.renderer = None
        self.encoder = ThreadPoolExecutor(max_workers=1)
        self.encoded: list[tuple[int, object]] = []

    def send(self, message) -> None:
        body = pickle.dumps(message, protocol=pickle.HIGHEST_PROTOCOL)
        data = memoryview(LENGTH.pack(len(body)) + body)
        while data:
            data = data[os.write(self.results, data):]

    def draw(self, index: int, source) -> None:
        page = make_page(source)
        if page is None:
            self.send(("none", index))
            return
        figure, png, in_pdf = page
        if in_pdf and needs_raster(figure):  # the PDF backend's own pass: in the parent
            self.send(("redo", index))
            return
        renderer = self.renderer = renderer_for(self.renderer, figure)
        recorder = PageRecorder() if in_pdf else None
        renderer.start_page(recorder)
        figure.draw(renderer)
        renderer.page = None
        if png is not None:
            self.encoded.append((index, encode_png(self.encoder, renderer, png, figure.dpi,
                                                   self.png_kwargs)))
        width_in, height_in = figure.get_size_inches()
        self.send(("page", index, (float(width_in), float(height_in), figure.dpi),
                   None if recorder is None else recorder.record()))

    def finish(self) -> None:
        self.encoder.shutdown(wait=True)
        for index, done in self.encoded:
            if done.exception() is not None:
                self.send(("png", index))
        self.send(("done",))
