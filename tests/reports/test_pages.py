"""Pages drawn once (reports/pages.py) against matplotlib's own two passes: the PNG is
pixel-identical to `Figure.savefig`'s, the PDF page has the same paths at the same
positions in points and the same text as `PdfPages.savefig`'s."""

from __future__ import annotations

import os
import re
import threading
import zlib

import numpy as np
import pytest
from matplotlib.backends.backend_pdf import PdfPages
from PIL import Image

from propdyn.reports.figures import PAGE_DPI, new_figure
from propdyn.reports.pages import default_workers, save_pages


def busy_figure():
    """Every primitive a report uses: lines, markers, a path collection (scatter), a poly
    collection (broken_barh), a shaded span, clipped data, rotated text, a log axis, a
    legend and a 3-D axes."""
    figure = new_figure("Title with ω and σ_BR")
    lines = figure.add_subplot(2, 2, 1)
    t = np.linspace(0, 10, 400)
    lines.plot(t, np.sin(t), label="sin", linestyle="--")
    lines.plot(t[::40], np.cos(t[::40]), "o", label="cos")
    lines.scatter([1, 2, 3], [0.5, -0.5, 0.2], s=[10, 40, 90], color="C3")
    lines.axvspan(2, 3, color="tab:orange", alpha=0.2)
    lines.set_ylim(-0.8, 0.8)  # the sine is clipped
    lines.set_ylabel("rotated label [deg]")
    # frameless, as in the reports: a frame's width is measured from the text, with Agg's
    # hinted metrics here (as in the PNG), the PDF backend's own there (0.5 pt apart)
    lines.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False)
    bars = figure.add_subplot(2, 2, 2)
    bars.broken_barh([(1, 2), (4, 1)], (0.6, 0.8), color="C1")
    bars.annotate("event", xy=(3, 1.0), rotation=90, fontsize=7)
    log = figure.add_subplot(2, 2, 3)
    log.semilogy(t, 1e-12 + t ** 4)
    space = figure.add_subplot(2, 2, 4, projection="3d")
    space.plot(np.cos(t), np.sin(t), t)
    return figure


def image_figure():
    figure = new_figure("heat map")
    axes = figure.add_subplot()
    image = axes.imshow(np.arange(12.0).reshape(3, 4), origin="lower", aspect="auto")
    figure.colorbar(image, ax=axes)
    return figure


def content(pdf_path) -> bytes:
    """Every decompressed content stream of the file, concatenated."""
    data = pdf_path.read_bytes()
    out = []
    for match in re.finditer(rb"stream\r?\n(.*?)\r?\nendstream", data, re.S):
        try:
            out.append(zlib.decompress(match.group(1)))
        except zlib.error:
            out.append(match.group(1))
    return b"\n".join(out)


def path_points(stream: bytes, operator: bytes) -> np.ndarray:
    pairs = re.findall(rb"(-?[\d.]+) (-?[\d.]+) " + operator + rb"\b", stream)
    return np.array(sorted((float(x), float(y)) for x, y in pairs))


def test_png_identical_and_pdf_the_same_drawing(tmp_path):
    reference = busy_figure()  # matplotlib's own two passes
    reference.savefig(tmp_path / "ref.png", dpi=PAGE_DPI)
    with PdfPages(tmp_path / "ref.pdf") as pdf:
        pdf.savefig(reference)
    save_pages([(busy_figure(), tmp_path / "once.png", True)], tmp_path / "once.pdf",
               metadata={"Creator": "test"}, png_kwargs={})

    assert np.array_equal(np.asarray(Image.open(tmp_path / "ref.png")),
                          np.asarray(Image.open(tmp_path / "once.png")))
    ref, once = content(tmp_path / "ref.pdf"), content(tmp_path / "once.pdf")
    for operator in (b"m", b"l", b"c", b"re"):  # every vertex and clip box, in points
        expected, got = path_points(ref, operator), path_points(once, operator)
        assert len(expected) > 4 and expected.shape == got.shape, operator
        assert np.abs(expected - got).max() < 0.05, operator
    shown = [stream.count(b" Tj") + stream.count(b" TJ") for stream in (ref, once)]
    assert shown[0] > 20 and shown[0] == shown[1]  # the same text runs
    assert ref.count(b" Do") == once.count(b" Do") > 0  # markers and collections


def test_pages_with_images_get_matplotlib_s_own_pdf_pass(tmp_path):
    """A heat map and its colour bar (rasterized solids): the PDF backend rasterizes them
    itself, so that page is drawn for the PDF as PdfPages.savefig draws it."""
    reference = image_figure()
    reference.savefig(tmp_path / "ref.png", dpi=PAGE_DPI)
    with PdfPages(tmp_path / "ref.pdf") as pdf:
        pdf.savefig(reference)
    save_pages([(image_figure(), tmp_path / "map.png", True)], tmp_path / "once.pdf",
               metadata={}, png_kwargs={})
    assert np.array_equal(np.asarray(Image.open(tmp_path / "ref.png")),
                          np.asarray(Image.open(tmp_path / "map.png")))
    sizes = [re.findall(rb"/Subtype /Image /Width (\d+) /Height (\d+)", path.read_bytes())
             for path in (tmp_path / "ref.pdf", tmp_path / "once.pdf")]
    assert len(sizes[0]) == 2 and sizes[0] == sizes[1]  # the map and the colour bar
    assert content(tmp_path / "ref.pdf") == content(tmp_path / "once.pdf")


def test_pages_in_order_and_png_only_pages(tmp_path):
    figures = [new_figure(f"page {k}") for k in range(3)]
    save_pages([(figures[0], None, True), (figures[1], tmp_path / "b.png", False),
                (figures[2], tmp_path / "c.png", True)], tmp_path / "r.pdf",
               metadata={"Title": "t"}, png_kwargs={"compress_level": 1})
    data = (tmp_path / "r.pdf").read_bytes()
    assert len(re.findall(rb"/Type /Page\b", data)) == 2
    assert (tmp_path / "b.png").exists() and (tmp_path / "c.png").exists()


def page_streams(pdf_path) -> list[bytes]:
    """Each page's content stream, decompressed, in the order of the page tree, with the
    names of fonts, alpha states and XObjects (numbered in order of first use) blanked."""
    data = pdf_path.read_bytes()
    objects = {int(number): body for number, body in
               re.findall(rb"(?m)^(\d+) 0 obj\n(.*?)\nendobj", data, re.S)}
    kids = re.search(rb"/Kids \[ ?(.*?)\]", data, re.S).group(1)
    streams = []
    for page in re.findall(rb"(\d+) 0 R", kids):
        contents = int(re.search(rb"/Contents (\d+) 0 R", objects[int(page)]).group(1))
        raw = re.search(rb"stream\r?\n(.*)\r?\nendstream", objects[contents], re.S).group(1)
        streams.append(re.sub(rb"/([A-Z][A-Za-z]?)\d+\b", rb"/\1#", zlib.decompress(raw)))
    return streams


def mixed_pages(tmp_path, tag):
    """A 3-D/log/marker page, a page made where it is drawn, an image page, no page, a
    PNG-only page and a last vector page."""
    return [(busy_figure(), tmp_path / f"{tag}-busy.png", True),
            lambda: (busy_figure(), tmp_path / f"{tag}-made.png", True),
            (image_figure(), tmp_path / f"{tag}-map.png", True),
            lambda: None,
            (new_figure("PNG only"), tmp_path / f"{tag}-only.png", False),
            (new_figure("last page"), None, True)]


def forked_pids(monkeypatch) -> list[int]:
    """The pids of the workers save_pages forks (other children of this test process, e.g.
    of earlier tests in the same pytest worker, are not theirs)."""
    pids, fork = [], os.fork

    def recorded():
        pid = fork()
        if pid:
            pids.append(pid)
        return pid

    monkeypatch.setattr(os, "fork", recorded)
    return pids


def test_two_processes_draw_the_same_report_as_one(tmp_path, monkeypatch):
    pids = forked_pids(monkeypatch)
    one = save_pages(mixed_pages(tmp_path, "one"), tmp_path / "one.pdf", metadata={},
                     png_kwargs={}, workers=1)
    two = save_pages(mixed_pages(tmp_path, "two"), tmp_path / "two.pdf", metadata={},
                     png_kwargs={}, workers=2)
    assert one == two == [True, True, True, False, True, True]
    for name in ("busy", "made", "map", "only"):
        assert np.array_equal(np.asarray(Image.open(tmp_path / f"one-{name}.png")),
                              np.asarray(Image.open(tmp_path / f"two-{name}.png"))), name
    streams = page_streams(tmp_path / "one.pdf")
    assert len(streams) == 4 and b"last page" not in streams[0]
    assert page_streams(tmp_path / "two.pdf") == streams  # the same pages, in order
    assert len(pids) == 1
    with pytest.raises(ChildProcessError):  # the worker was waited for
        os.waitpid(pids[0], os.WNOHANG)


def test_a_page_the_worker_fails_is_drawn_here(tmp_path):
    parent = os.getpid()

    def fails_in_the_worker():
        if os.getpid() != parent:
            raise RuntimeError("worker only")
        return busy_figure(), tmp_path / "b.png", True

    pages = [fails_in_the_worker] * 4 + [(new_figure("end"), tmp_path / "e.png", True)]
    assert save_pages(pages, tmp_path / "r.pdf", metadata={}, png_kwargs={}, workers=2) \
        == [True] * 5
    assert len(page_streams(tmp_path / "r.pdf")) == 5


def test_an_error_of_a_page_raises_here_and_the_worker_is_gone(tmp_path, monkeypatch):
    pids = forked_pids(monkeypatch)
    def broken():
        raise ValueError("no such data")

    pages = [(new_figure(f"page {k}"), tmp_path / f"{k}.png", True) for k in range(4)]
    with pytest.raises(ValueError, match="no such data"):
        save_pages(pages + [broken], tmp_path / "r.pdf", metadata={}, png_kwargs={}, workers=2)
    assert len(pids) == 1
    with pytest.raises(ChildProcessError):
        os.waitpid(pids[0], os.WNOHANG)


def test_one_process_while_another_thread_runs():
    assert default_workers(10) in (1, 2)
    stop = threading.Event()
    other = threading.Thread(target=stop.wait)
    other.start()
    try:
        assert default_workers(10) == 1
    finally:
        stop.set()
        other.join()
    assert default_workers(1) == 1
