"""Text and patches drawn over rendered frames with Pillow (which matplotlib brings)."""

from __future__ import annotations

from functools import lru_cache

import numpy as np
from PIL import Image, ImageDraw, ImageFont

Font = ImageFont.ImageFont | ImageFont.FreeTypeFont


@lru_cache(maxsize=4)
def font(size: int) -> Font:
    try:
        return ImageFont.load_default(size=size)
    except (TypeError, ImportError):  # Pillow < 10.1 or without FreeType: the bitmap font
        return ImageFont.load_default()


def line_height(font: Font) -> int:
    box = font.getbbox("Ag")
    return int(box[3] - box[1]) + 5


def draw_lines(image: np.ndarray, lines: list[str], font: Font) -> None:
    """Draw white text on a darkened box in the top-left corner, in place."""
    step = line_height(font)
    text_w = max(int(font.getlength(line)) for line in lines)
    x1 = min(image.shape[1], text_w + 14)
    y1 = min(image.shape[0], step * len(lines) + 10)
    # Only the box is converted to a Pillow image: converting the whole frame costs more.
    box = (image[:y1, :x1] * 0.35).astype(np.uint8)
    canvas = Image.fromarray(box)
    draw = ImageDraw.Draw(canvas)
    for k, line in enumerate(lines):
        draw.text((7, 5 + k * step), line, fill=(255, 255, 255), font=font)
    image[:y1, :x1] = np.asarray(canvas)


def paste(image: np.ndarray, rgba: np.ndarray, x: int, y: int) -> None:
    """Alpha-blend an RGBA patch onto image at column x, row y, in place (clipped)."""
    h = min(rgba.shape[0], image.shape[0] - y)
    w = min(rgba.shape[1], image.shape[1] - x)
    if x < 0 or y < 0 or h <= 0 or w <= 0:
        return
    patch = rgba[:h, :w].astype(np.float32)
    alpha = patch[..., 3:] / 255.0
    region = image[y : y + h, x : x + w].astype(np.float32)
    image[y : y + h, x : x + w] = (patch[..., :3] * alpha + region * (1 - alpha)).astype(np.uint8)
