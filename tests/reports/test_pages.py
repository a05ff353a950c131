"""Pages drawn once (reports/pages.py) against matplotlib's own two passes: the PNG is
pixel-identical to `Figure.savefig`'s, the PDF page has the same paths at the same
positions in points and the same text as `PdfPages.savefig`'s."""

from __future__ import annotations

import re
import zlib

import numpy as np
from matplotlib.backends.backend_pdf import PdfPages
from PIL import Image

from propdyn.reports.figures import PAGE_DPI, new_figure
from propdyn.reports.pages import save_pages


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
