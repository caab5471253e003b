"""The report's picture flowable: an image with a label box, in the report's fonts.

The fonts are the factory's, not class state: two reports built at once (or one
after a report without DejaVu) never share them.
"""
from __future__ import annotations

import io

from .. import scene

__all__ = ["PictureFactory"]


def _picture_class():
    from reportlab.lib.utils import ImageReader
    from reportlab.platypus import Flowable

    class Picture(Flowable):
        """An image with an optional label box in its top-right corner (real text)."""

        def __init__(self, png, width, height, label=None, label_rgb=None, border=True,
                     empty_text=None, *, font="Helvetica", font_bold="Helvetica-Bold"):
            super().__init__()
            self.font, self.font_bold = font, font_bold
            self.png, self.width, self.height = png, width, height
            self.label, self.label_rgb, self.border = label, label_rgb, border
            self.empty_text = empty_text

        def wrap(self, *_):
            return self.width, self.height

        def draw(self):
            c = self.canv
            if self.png is not None:
                c.drawImage(ImageReader(io.BytesIO(self.png)), 0, 0, self.width, self.height,
                            preserveAspectRatio=True, anchor="c")
            else:
                c.setFillColorRGB(0.96, 0.96, 0.96)
                c.rect(0, 0, self.width, self.height, stroke=0, fill=1)
                if self.empty_text:
                    c.setFillColorRGB(0.45, 0.45, 0.45)
                    c.setFont(self.font, 7)
                    c.drawCentredString(self.width / 2, self.height / 2 - 2, self.empty_text)
            if self.border:
                c.setStrokeColorRGB(0.8, 0.8, 0.8)
                c.setLineWidth(0.4)
                c.rect(0, 0, self.width, self.height, stroke=1, fill=0)
            if self.label:
                size = 7.5 if self.width > 50 else 7
                c.setFont(self.font_bold, size)
                tw = c.stringWidth(self.label, self.font_bold, size)
                bw, bh = tw + 4, size + 3
                x, y = self.width - bw, self.height - bh
                rgb = self.label_rgb or (1, 1, 1)
                c.setFillColorRGB(*rgb)
                c.rect(x, y, bw, bh, stroke=0, fill=1)
                c.setFillColorRGB(*scene.text_color(rgb))
                c.drawString(x + 2, y + 2.3, self.label)

    return Picture


class PictureFactory:
    """Makes :class:`Picture` flowables in the report's fonts (reportlab imported on first use)."""

    def __init__(self, font: str, font_bold: str):
        self.font, self.font_bold = font, font_bold
        self._cls = None

    def __call__(self, *args, **kwargs):
        if self._cls is None:
            self._cls = _picture_class()
        kwargs.setdefault("font", self.font)
        kwargs.setdefault("font_bold", self.font_bold)
        return self._cls(*args, **kwargs)
