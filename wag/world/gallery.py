"""The world gallery: the whole city from above, a zoomed district, and eight aerial/panorama
pairs with the ground location marked on its grid tile (``wag world gallery``)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from wag.geo import POSITIVE


def gallery_figure(
    world,
    map_px: int = 1024,
    workers: int = 1,
    n_pairs: int = 8,
    seed: int = 0,
    route: str | None = None,
):
    """A matplotlib figure of the world (see module doc). ``route``: a route preset drawn on
    the overview (default: the first preset of the world)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    g = world.grid
    x0, y0, x1, y1 = g.bounds
    overview = world.render_map(map_px, workers=workers)
    rng = np.random.default_rng(seed)
    # zoomed district: 1/8 of the city (at least 8 tiles) beside downtown (core, river, homes)
    zoom_m = max(8 * g.tile_m, (x1 - x0) / 8)
    fx, fy = world.config["plan"]["core_xy_frac"]
    zc = (x0 + fx * (x1 - x0) - 0.4 * zoom_m, y0 + fy * (y1 - y0) - 0.45 * zoom_m)
    zc = (
        float(np.clip(zc[0], x0 + zoom_m / 2, x1 - zoom_m / 2)),
        float(np.clip(zc[1], y0 + zoom_m / 2, y1 - zoom_m / 2)),
    )
    zoom = world.render_aerial(zc, zoom_m, 768)
    pts = world.sample_street_xy(n_pairs, rng, None)

    fig = plt.figure(figsize=(13, 6.5 + 1.15 * n_pairs / 2), dpi=72)
    gs = fig.add_gridspec(
        2 + n_pairs // 2,
        4,
        height_ratios=[5.5, 0.2] + [1.0] * (n_pairs // 2),
        width_ratios=[1, 4, 1, 4],
        hspace=0.25,
        wspace=0.08,
    )
    ax = fig.add_subplot(gs[0, :2])
    ax.imshow(overview, extent=(x0 / 1000, x1 / 1000, y0 / 1000, y1 / 1000))
    routes = world.config["routes"]["presets"]
    rname = route or next(iter(routes))
    r = world.route(rname)
    ax.plot(
        r.path_xy[:, 0] / 1000,
        r.path_xy[:, 1] / 1000,
        "-",
        color="#ff3030",
        lw=1.2,
        label=f"route {rname}",
    )
    for name, col in (("test", "#00e5ff"), ("val", "#ffd000")):
        for a, b, c, d in world.split_regions[name]:
            ax.plot(
                [a / 1000, c / 1000, c / 1000, a / 1000, a / 1000],
                [b / 1000, b / 1000, d / 1000, d / 1000, b / 1000],
                color=col,
                lw=1.2,
                label=f"{name} region",
            )
    h = 0.5 * zoom_m / 1000
    ax.plot(
        [zc[0] / 1000 - h, zc[0] / 1000 + h, zc[0] / 1000 + h, zc[0] / 1000 - h, zc[0] / 1000 - h],
        [zc[1] / 1000 - h, zc[1] / 1000 - h, zc[1] / 1000 + h, zc[1] / 1000 + h, zc[1] / 1000 - h],
        "w--",
        lw=1,
    )
    ax.plot(pts[:, 0] / 1000, pts[:, 1] / 1000, "o", ms=5, mfc="none", mec="#ff00ff")
    for k, p in enumerate(pts):
        ax.annotate(
            str(k + 1),
            (p[0] / 1000, p[1] / 1000),
            color="#ff00ff",
            fontsize=8,
            xytext=(3, 3),
            textcoords="offset points",
        )
    ax.set_xlabel("east (km)")
    ax.set_ylabel("north (km)")
    ax.set_title(
        f"{world.preset}: {g.rows}x{g.cols} tiles of {g.tile_m:g} m, seed {world.seed}, "
        f"difficulty {world.difficulty:g}",
        fontsize=10,
    )
    ax.legend(loc="lower left", fontsize=7)
    az = fig.add_subplot(gs[0, 2:])
    az.imshow(
        zoom,
        extent=(
            (zc[0] - zoom_m / 2) / 1000,
            (zc[0] + zoom_m / 2) / 1000,
            (zc[1] - zoom_m / 2) / 1000,
            (zc[1] + zoom_m / 2) / 1000,
        ),
    )
    az.set_title(f"district {zoom_m / 1000:.2f} km square (white box)", fontsize=10)
    az.set_xlabel("east (km)")
    for k, p in enumerate(pts):
        row, col = 2 + k // 2, 2 * (k % 2)
        idx = int(g.index_of_xy(p[None])[0])
        i, j = divmod(idx, g.cols)
        tile = world.render_tile(i, j, 64)
        tb = g.tile_bounds((i, j))
        a1 = fig.add_subplot(gs[row, col])
        a1.imshow(tile, extent=(0, 64, 0, 64))
        u, v = (p[0] - tb[0]) / g.tile_m * 64, (p[1] - tb[1]) / g.tile_m * 64
        kind = "pos" if int(g.classify(p[None])[0]) == POSITIVE else "semi"
        a1.plot([u], [v], "+", color="#ff00ff", ms=9, mew=2)
        a1.set_axis_off()
        a1.set_title(f"{k + 1}: tile ({i},{j}) {kind}", fontsize=7)
        cap = k % world.n_ground
        a2 = fig.add_subplot(gs[row, col + 1])
        a2.imshow(world.render_panorama(p, (64, 256), cap), extent=(0, 360, -45, 45), aspect="auto")
        a2.set_xticks([0, 90, 180, 270, 360], ["N", "E", "S", "W", "N"], fontsize=7)
        a2.set_yticks([])
        a2.set_title(f"{k + 1}: panorama, ground capture {cap}", fontsize=7)
    return fig


def save_gallery(
    world, path: str | Path, map_px: int = 1024, workers: int = 1, seed: int = 0
) -> Path:
    """Render the gallery to a PNG (written atomically)."""
    import io

    from PIL import Image

    from wag.io import write_bytes

    fig = gallery_figure(world, map_px=map_px, workers=workers, seed=seed)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", bbox_inches="tight")
    import matplotlib.pyplot as plt

    plt.close(fig)
    im = Image.open(io.BytesIO(buf.getvalue())).convert("RGB")
    out = io.BytesIO()
    im.quantize(colors=256, method=Image.Quantize.MEDIANCUT).save(out, format="PNG", optimize=True)
    path = Path(path)
    write_bytes(path, out.getvalue())
    return path
