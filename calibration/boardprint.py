"""Print the board at scale (PDF or PNG) with the marker positions marked, from the board YAML."""

from __future__ import annotations

from pathlib import Path

from calibration.board import BoardSpec
from calibration.errors import InputError


def print_board(board: BoardSpec, out: Path, dpi: int = 150) -> Path:
    """Draw the board 1:1 (page size = board size) with marker centres, names, and a 100 mm scale bar."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Circle, Rectangle

    if out.suffix.lower() not in (".pdf", ".png"):
        raise InputError(f"output {out}: give a .pdf or .png file")
    x0, y0, x1, y1 = board.extent
    w_mm, h_mm = x1 - x0, y1 - y0
    fig = plt.figure(figsize=(w_mm / 25.4, h_mm / 25.4), dpi=dpi)
    ax = fig.add_axes((0, 0, 1, 1))
    ax.set_xlim(x0, x1)
    ax.set_ylim(y1, y0)  # board y down
    ax.set_aspect("equal")
    ax.axis("off")
    s = board.square_mm
    for i in range(-1, board.cols):
        for j in range(-1, board.rows):
            if (i + j) % 2 == 0:
                ax.add_patch(Rectangle((i * s, j * s), s, s, color="black", lw=0))
    r = board.marker_diameter_mm / 2
    for name, (x, y) in zip(board.marker_names, board.marker_xy):
        asym = name == board.asymmetric_marker
        ax.add_patch(Circle((x, y), r, fill=False, ec="red" if asym else "tab:blue", lw=1.0))
        ax.plot([x - r, x + r], [y, y], color="red" if asym else "tab:blue", lw=0.5)
        ax.plot([x, x], [y - r, y + r], color="red" if asym else "tab:blue", lw=0.5)
        ax.text(x + r, y - r, name, fontsize=5, color="red" if asym else "tab:blue")
    ax.plot([x0 + 10, x0 + 110], [y1 - 8, y1 - 8], color="black", lw=1)
    ax.text(
        x0 + 10,
        y1 - 11,
        f"100 mm | {board.board_id} | {board.cols}x{board.rows} inner corners, {s:g} mm squares, "
        f"marker centres {board.marker_height_mm:g} mm above the surface; origin = first inner corner (top-left)",
        fontsize=4,
    )
    ax.plot([0], [0], marker="+", color="green", ms=8)
    fig.savefig(out, dpi=dpi)
    plt.close(fig)
    return out
