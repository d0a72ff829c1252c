"""Render the diagrams of docs/ from their YAML sources: docs/diagrams/<name>.yaml -> docs/diagrams/<name>.svg.

    .venv/bin/python scripts/draw_diagrams.py            # rewrite every SVG
    .venv/bin/python scripts/draw_diagrams.py --check    # exit 1 if an SVG differs from its source

A source has bands (horizontal strips, e.g. one per layer), boxes placed on a grid of columns and rows, and
edges between boxes, drawn as straight arrows with a label. The output is plain SVG text, the same bytes for
the same source, so a test can keep the committed file equal to its source.

Source format:

    title: One ~/plan request
    grid: {column_width: 230, row_height: 96, box_width: 200, box_height: 52}
    bands:
      - {label: node, rows: [1, 2]}           # first and last row of the band
    boxes:
      plan: {label: "~/plan\\nPlannerNode._on_plan", column: 0, row: 1}
    edges:
      - {from: client, to: plan, label: "1 request", dashed: false, at: 0.5, dy: 0, bend: 0}

`at` places an edge's label along it (0 = start, 1 = end), `dy` shifts it down [px], `bend` shifts the whole
edge sideways [px]; a box with `style: external` is drawn shaded (something outside the package).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from xml.sax.saxutils import escape

import yaml

DIAGRAMS = Path(__file__).resolve().parent.parent / "docs" / "diagrams"
GRID = {"column_width": 230, "row_height": 96, "box_width": 200, "box_height": 52, "margin": 24, "band_label": 96}
FONT = 12            # px, box text
LABEL_FONT = 11      # px, edge labels
CHAR_WIDTH = 0.6     # width of a character in units of the font size (a monospace estimate)
BAND_FILLS = ("#eef3fb", "#f4f8ee", "#fbf3e9", "#f3eefb", "#eef8f7")


def _num(x: float) -> str:
    """Format a coordinate with one decimal and no trailing zeros, so the output is stable."""
    text = f"{x:.1f}"
    return text[:-2] if text.endswith(".0") else text


def _clip(cx: float, cy: float, dx: float, dy: float, half_w: float, half_h: float) -> tuple[float, float]:
    """Return where the ray from a box centre in direction (dx, dy) leaves the box (half sizes in px)."""
    scale = min(half_w / abs(dx) if dx else float("inf"), half_h / abs(dy) if dy else float("inf"))
    return cx + dx * scale, cy + dy * scale


def render(source: dict) -> str:
    """Return the SVG text of one diagram source."""
    grid = {**GRID, **source.get("grid", {})}
    boxes = source["boxes"]
    columns = 1 + max(int(b["column"]) for b in boxes.values())
    rows = 1 + max(int(b["row"]) for b in boxes.values())
    left = grid["margin"] + grid["band_label"]
    top = grid["margin"] + (30 if source.get("title") else 0)
    width = left + columns * grid["column_width"] + grid["margin"]
    height = top + rows * grid["row_height"] + grid["margin"]
    half_w, half_h = grid["box_width"] / 2, grid["box_height"] / 2

    def centre(box: dict) -> tuple[float, float]:
        return (left + (float(box["column"]) + 0.5) * grid["column_width"],
                top + (float(box["row"]) + 0.5) * grid["row_height"])

    out = [f'<svg xmlns="http://www.w3.org/2000/svg" width="{_num(width)}" height="{_num(height)}" '
           f'viewBox="0 0 {_num(width)} {_num(height)}" font-family="DejaVu Sans, Arial, sans-serif">',
           "<defs>",
           '<marker id="arrow" viewBox="0 0 10 10" refX="10" refY="5" markerWidth="8" markerHeight="8" '
           'orient="auto-start-reverse"><path d="M 0 0 L 10 5 L 0 10 z" fill="#333"/></marker>',
           "</defs>",
           f'<rect x="0" y="0" width="{_num(width)}" height="{_num(height)}" fill="white"/>']
    if source.get("title"):
        out.append(f'<text x="{_num(grid["margin"])}" y="{_num(grid["margin"] + 12)}" font-size="16" '
                   f'font-weight="bold">{escape(source["title"])}</text>')
    for i, band in enumerate(source.get("bands", [])):
        first, last = band["rows"]
        y0 = top + first * grid["row_height"] + 4
        y1 = top + (last + 1) * grid["row_height"] - 4
        out.append(f'<rect x="{_num(grid["margin"])}" y="{_num(y0)}" width="{_num(width - 2 * grid["margin"])}" '
                   f'height="{_num(y1 - y0)}" rx="8" fill="{BAND_FILLS[i % len(BAND_FILLS)]}" stroke="#c8c8c8"/>')
        lines = str(band["label"]).split("\n")
        for j, line in enumerate(lines):
            y = (y0 + y1) / 2 + (j - (len(lines) - 1) / 2) * 15 + 4
            out.append(f'<text x="{_num(grid["margin"] + 10)}" y="{_num(y)}" font-size="13" font-weight="bold" '
                       f'fill="#555">{escape(line)}</text>')
    labels = []
    for edge in source.get("edges", []):
        (x0, y0), (x1, y1) = centre(boxes[edge["from"]]), centre(boxes[edge["to"]])
        bend = float(edge.get("bend", 0))
        # A bent edge leaves and enters its boxes offset sideways, so two edges between one pair stay apart.
        dx, dy = x1 - x0, y1 - y0
        length = (dx * dx + dy * dy) ** 0.5
        nx, ny = (-dy / length, dx / length) if length else (0.0, 0.0)
        x0, y0, x1, y1 = x0 + nx * bend, y0 + ny * bend, x1 + nx * bend, y1 + ny * bend
        sx, sy = _clip(x0, y0, dx, dy, half_w, half_h)
        ex, ey = _clip(x1, y1, -dx, -dy, half_w, half_h)
        dash = ' stroke-dasharray="5 4"' if edge.get("dashed") else ""
        out.append(f'<line x1="{_num(sx)}" y1="{_num(sy)}" x2="{_num(ex)}" y2="{_num(ey)}" stroke="#333" '
                   f'stroke-width="1.4"{dash} marker-end="url(#arrow)"/>')
        if edge.get("label"):
            at = float(edge.get("at", 0.5))
            labels.append((sx + (ex - sx) * at, sy + (ey - sy) * at + float(edge.get("dy", 0)), str(edge["label"])))
    for name in boxes:
        box = boxes[name]
        cx, cy = centre(box)
        fill = "#fff8d6" if box.get("style") == "external" else "white"
        out.append(f'<rect x="{_num(cx - half_w)}" y="{_num(cy - half_h)}" width="{_num(grid["box_width"])}" '
                   f'height="{_num(grid["box_height"])}" rx="5" fill="{fill}" stroke="#333" stroke-width="1.2"/>')
        lines = str(box["label"]).split("\n")
        for j, line in enumerate(lines):
            y = cy + (j - (len(lines) - 1) / 2) * (FONT + 3) + FONT / 3
            weight = ' font-weight="bold"' if j == 0 else ""
            out.append(f'<text x="{_num(cx)}" y="{_num(y)}" font-size="{FONT}" text-anchor="middle"{weight}>'
                       f'{escape(line)}</text>')
    for x, y, text in labels:   # last, so no line crosses a label
        w = len(text) * LABEL_FONT * CHAR_WIDTH + 8
        out.append(f'<rect x="{_num(x - w / 2)}" y="{_num(y - 9)}" width="{_num(w)}" height="16" rx="3" '
                   f'fill="white" fill-opacity="0.92" stroke="#999" stroke-width="0.6"/>')
        out.append(f'<text x="{_num(x)}" y="{_num(y + 3)}" font-size="{LABEL_FONT}" text-anchor="middle" '
                   f'fill="#123">{escape(text)}</text>')
    out.append("</svg>")
    return "\n".join(out) + "\n"


def sources(folder: Path = DIAGRAMS) -> list[Path]:
    """Return the diagram sources of a folder."""
    return sorted(folder.glob("*.yaml"))


def main(argv=None) -> int:
    """Render (or, with --check, compare) every diagram; return the exit code."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--check", action="store_true", help="only compare; exit 1 when an SVG is out of date")
    args = parser.parse_args(argv)
    stale = []
    for src in sources():
        svg = src.with_suffix(".svg")
        text = render(yaml.safe_load(src.read_text()))
        if args.check:
            if not svg.is_file() or svg.read_text() != text:
                stale.append(svg)
        else:
            svg.write_text(text)
            print(f"wrote {svg}")
    for svg in stale:
        print(f"{svg} is out of date: run scripts/draw_diagrams.py", file=sys.stderr)
    return 1 if stale else 0


if __name__ == "__main__":
    sys.exit(main())
