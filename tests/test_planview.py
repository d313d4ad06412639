"""Plan views and value charts (solver/formats/planview.py, glyphs.py, png.py).

References: closed forms (a linear field, a step, the geometry's extent), an independent image
reader (PIL, matplotlib.image) and rasteriser (FreeType through PIL) where installed, scipy's
connected components, and the inputs themselves (the printed values).
"""
import io
import re
import zlib

import numpy as np
import pytest

from solver.core.errors import SolverError
from solver.core.lamps import desk
from solver.core.mesh import make_patches
from solver.formats import glyphs, planview
from solver.formats.png import pdf_bytes, png_bytes


# --- geometry helpers ------------------------------------------------------------------------

def rectangle_patches(width=4.0, depth=3.0, patch=0.4, z=0.0):
    return make_patches(desk(width, depth, z, centre_xy=(width / 2, depth / 2), quads=(1, 1)), patch)


def jittered_corners(nx=9, ny=7, width=2.0, depth=1.5, seed=3):
    """(T, 3, 3) an irregular triangulation of [0, width] x [0, depth] (z = 0): a grid whose
    interior vertices are moved by up to 30 % of the spacing, each quad cut along a random diagonal."""
    rng = np.random.default_rng(seed)
    x, y = np.meshgrid(np.linspace(0, width, nx + 1), np.linspace(0, depth, ny + 1), indexing="xy")
    jitter = rng.uniform(-0.3, 0.3, (2,) + x.shape) * np.array([width / nx, depth / ny])[:, None, None]
    jitter[:, [0, -1], :] = 0
    jitter[:, :, [0, -1]] = 0
    v = np.stack([(x + jitter[0]).ravel(), (y + jitter[1]).ravel(), np.zeros(x.size)], 1)
    tris = []
    for j in range(ny):
        for i in range(nx):
            a, b, c, d = j * (nx + 1) + i, j * (nx + 1) + i + 1, (j + 1) * (nx + 1) + i + 1, (j + 1) * (nx + 1) + i
            tris += [(a, b, c), (a, c, d)] if rng.random() < 0.5 else [(a, b, d), (b, c, d)]
    return v[np.array(tris)]


def world_at_pixels(pic):
    """(u, v) view coordinates of every map pixel's centre."""
    x0, y0, x1, y1 = pic.map_box
    u0, v0 = pic.origin
    cols, rows = np.meshgrid(np.arange(x1 - x0) + 0.5, np.arange(y1 - y0) + 0.5)
    return u0 + cols / pic.px_per_m, v0 - rows / pic.px_per_m


def boxes_ok(pic):
    """No two placed boxes intersect; every box lies inside the image."""
    h, w = pic.rgb.shape[:2]
    b = np.array([lb.box for lb in pic.labels])
    assert len(b)
    assert (b[:, 0] >= 0).all() and (b[:, 1] >= 0).all() and (b[:, 2] <= w).all() and (b[:, 3] <= h).all()
    assert (b[:, 2] > b[:, 0]).all() and (b[:, 3] > b[:, 1]).all()
    hit = ((b[:, None, 0] < b[None, :, 2]) & (b[None, :, 0] < b[:, None, 2])
           & (b[:, None, 1] < b[None, :, 3]) & (b[None, :, 1] < b[:, None, 3]))
    np.fill_diagonal(hit, False)
    assert not hit.any(), [(pic.labels[i], pic.labels[j]) for i, j in zip(*np.nonzero(hit))][:3]


def lamp_field(c):
    """Two lamps over a floor, a dip between them: a field with closed and open isolux lines."""
    x, y = c[..., 0], c[..., 1]
    return (40 / (1 + ((x - 1.2) ** 2 + (y - 1.5) ** 2) / 0.8) + 40 / (1 + ((x - 2.8) ** 2 + (y - 1.5) ** 2) / 0.8)
            + 5 * np.cos(3 * x))


# --- size, aspect ratio, view ----------------------------------------------------------------

@pytest.mark.parametrize("width,depth,long_side", [(4.0, 3.0, 1200), (0.6, 3.0, 1200), (1.0, 0.6, 800)])
def test_image_has_the_geometrys_aspect_ratio(width, depth, long_side):
    p = rectangle_patches(width, depth, min(width, depth) / 4)
    pic = planview.plan_view_png(None, p.corners, lamp_field(p.centroids), title_name="Floor", long_side_px=long_side)
    assert max(pic.rgb.shape[:2]) == long_side
    x0, y0, x1, y1 = pic.map_box
    # each side is the geometry's extent times one scale, rounded to whole pixels (+-0.5 px each)
    assert abs((x1 - x0) - width * pic.px_per_m) <= 0.5
    assert abs((y1 - y0) - depth * pic.px_per_m) <= 0.5
    aspect = (x1 - x0) / (y1 - y0)
    assert abs(aspect / (width / depth) - 1) <= 0.5 / (x1 - x0) + 0.5 / (y1 - y0)
    assert pic.view.name == "plan" and pic.origin == pytest.approx((0.0, depth))


def test_a_wall_is_seen_in_its_own_plane_with_height_up():
    # a wall at y = 3 facing -y (into the room), 4 m long, 2.8 m high
    p = make_patches(desk(4.0, 2.8, 0.0, centre_xy=(2.0, 1.4), quads=(1, 1)), 0.4)
    corners = np.stack([p.corners[..., 0], np.full(p.corners.shape[:2], 3.0), p.corners[..., 1]], -1)  # normal -y
    values = 10 + corners.mean(1)[:, 2] * 5
    pic = planview.plan_view_png(None, corners, values, title_name="Wall")
    assert pic.view.name == "surface"
    np.testing.assert_allclose(pic.view.w, [0, -1, 0], atol=1e-12)
    np.testing.assert_allclose(pic.view.v, [0, 0, 1], atol=1e-12)
    x0, y0, x1, y1 = pic.map_box
    assert abs((x1 - x0) / (y1 - y0) / (4.0 / 2.8) - 1) <= 0.5 / (x1 - x0) + 0.5 / (y1 - y0)
    # height up: the top map row is brighter (the field grows with z)
    assert np.nanmean(pic.field[0]) > np.nanmean(pic.field[-1])
    # the view can be forced; a plan view sees this wall edge-on
    with pytest.raises(SolverError, match="edge-on"):
        planview.plan_view_png(None, corners, values, title_name="Wall", view="plan")


@pytest.mark.parametrize("tilt_deg,expected", [(0, "plan"), (20, "plan"), (60, "surface"), (90, "surface")])
def test_auto_view_follows_the_mean_normal(tilt_deg, expected):
    t = np.radians(tilt_deg)
    normals = np.array([[0.0, np.sin(t), np.cos(t)]])
    assert planview.choose_view(normals, [1.0]).name == expected


def test_a_ring_of_walls_has_no_single_view():
    normals = np.array([[1.0, 0, 0], [-1.0, 0, 0], [0, 1.0, 0], [0, -1.0, 0]])
    with pytest.raises(SolverError, match="view its parts separately"):
        planview.choose_view(normals, np.ones(4))
    with pytest.raises(SolverError, match="no plane"):
        planview.choose_view(normals, np.ones(4), "surface")


# --- interpolation against closed forms ------------------------------------------------------

def test_a_linear_field_is_reproduced_exactly_to_the_boundary():
    corners = jittered_corners()
    a, bx, by = 3.0, 5.0, -2.0
    cen = corners.mean(1)
    values = a + bx * cen[:, 0] + by * cen[:, 1]
    pic = planview.plan_view_png(None, corners, values, title_name="Linear", levels=[])
    u, v = world_at_pixels(pic)
    exact = a + bx * u + by * v
    assert np.isfinite(pic.field).all()  # every pixel of the rectangle covered: no crack
    # exact in exact arithmetic (the gradients, corner and midpoint values and the quadratic are
    # exact for a linear field); rounding in the least squares and barycentrics stays ~1e-12
    span = np.ptp(exact)
    assert np.abs(pic.field - exact).max() <= 1e-9 * span
    # the colours are those of the exact values (+-1 of 255 for the rounding)
    x0, y0, x1, y1 = pic.map_box
    want = planview.colour_map(planview.normalise(exact.ravel(), *pic.scale)) * 255
    got = pic.rgb[y0:y1, x0:x1].reshape(-1, 3).astype(float)
    assert np.abs(got - want).max() <= 1.0 + 1e-6


def test_a_linear_field_across_t_junctions_has_no_seam():
    # a 2 x 1 m strip: the left square cut into 8 x 8 patches per triangle, the right one (four
    # triangles about its centre) into 5 x 5: their patches meet in T-junctions along x = 1
    left = np.array([[[0, 0, 0], [1, 0, 0], [1, 1, 0]], [[0, 0, 0], [1, 1, 0], [0, 1, 0]]], float)
    c = np.array([1.5, 0.5, 0])
    sq = np.array([[1, 0, 0], [2, 0, 0], [2, 1, 0], [1, 1, 0]], float)
    right = np.array([[sq[k], sq[(k + 1) % 4], c] for k in range(4)])
    from solver.core.mesh import Mesh
    corners = []
    for tri, n in ((left, 0.18), (right, 0.2)):
        verts = tri.reshape(-1, 3)
        corners.append(make_patches(Mesh(verts, np.arange(len(verts)).reshape(-1, 3), None, "m"), n).corners)
    corners = np.concatenate(corners)
    cen = corners.mean(1)
    values = 7.0 + 4.0 * cen[:, 0] - 3.0 * cen[:, 1]
    pic = planview.plan_view_png(None, corners, values, title_name="T", levels=[])
    u, v = world_at_pixels(pic)
    assert np.isfinite(pic.field).all()
    assert np.abs(pic.field - (7.0 + 4.0 * u - 3.0 * v)).max() <= 1e-9 * 7.0


def test_a_smooth_field_is_smooth_across_patch_edges():
    """No faceting or seam: neighbouring pixels differ by at most about the field's gradient over
    one pixel (2x margin for the interpolant's O(h) gradient error); one flat colour per patch
    would jump by |grad| x patch size, 50 x more here."""
    p = rectangle_patches(2.0, 2.0, 0.2)
    values = (p.centroids[:, 0] ** 2 + p.centroids[:, 1] ** 2)
    pic = planview.plan_view_png(None, p.corners, values, title_name="Smooth", levels=[])
    max_grad = 2 * np.hypot(2.0, 2.0)  # |grad (x^2 + y^2)| on [0, 2]^2
    bound = 2 * max_grad / pic.px_per_m
    assert np.abs(np.diff(pic.field, axis=0)).max() <= bound
    assert np.abs(np.diff(pic.field, axis=1)).max() <= bound


def test_a_shadow_edge_barely_overshoots():
    """Steps: 10 lx in a shadow, 25 beyond it, 40 at the far end (so that the picture's clamp to
    the extremes does not hide what happens at the first step). The limited gradients and the
    quadratics round the 10 -> 25 step's corner by 8.3 % of the step on this mesh (measured);
    bound 10 %. Unlimited gradients carry 25 + 4.7 lx (31 %) beside the edge."""
    p = rectangle_patches(4.0, 2.0, 0.2)
    x = p.centroids[:, 0]
    values = np.where(x < 1.0, 10.0, 25.0) + np.where(x > 3.5, 15.0, 0.0)
    pic = planview.plan_view_png(None, p.corners, values, title_name="Step", levels=[])
    u, _ = world_at_pixels(pic)
    near = pic.field[(u > 0.3) & (u < 3.0)]
    assert near.min() >= 10.0 - 1.5 and near.max() <= 25.0 + 1.5
    # the extremes, up to the limiter's slack (1e-9 of the 30 lx range)
    assert np.nanmin(pic.field) >= 10.0 - 4e-8 and np.nanmax(pic.field) <= 40.0 + 4e-8


def test_the_underside_of_a_desk_is_hidden_in_plan():
    top = rectangle_patches(1.6, 0.8, 0.2, z=0.75)
    under = top.corners[:, ::-1].copy()
    under[..., 2] = 0.72
    corners = np.concatenate([top.corners, under])
    values = np.concatenate([np.full(len(top), 50.0) + top.centroids[:, 0], np.zeros(len(top))])
    pic = planview.plan_view_png(None, corners, values, title_name="Desk")
    assert np.nanmin(pic.field) >= 50.0 - 1e-9  # the top, not the 0 lx underside
    titles = [lb.text for lb in pic.labels if lb.kind == "title"]
    assert f"min {planview.format_stat(values[:len(top)].min())} lx" in titles
    assert any("50 % of its area in view" in t for t in titles)


# --- labels ----------------------------------------------------------------------------------

def many_lamps(c):
    """A 4 x 3 grid of lamps: dense isolux lines in many closed pieces, crowding their labels."""
    x, y = c[..., 0], c[..., 1]
    return sum(30 / (1 + ((x - 0.5 - i) ** 2 + (y - 0.5 - j) ** 2) / 0.05) for i in range(4) for j in range(3))


@pytest.mark.parametrize("width,depth,long_side,field", [(4.0, 3.0, 1200, lamp_field), (4.0, 3.0, 300, lamp_field),
                                                         (0.6, 3.0, 1200, lamp_field), (8.0, 0.5, 1200, lamp_field),
                                                         (4.0, 3.0, 1200, many_lamps), (4.0, 3.0, 400, many_lamps)])
def test_labels_never_overlap_and_stay_inside(width, depth, long_side, field):
    p = rectangle_patches(width, depth, min(width, depth) / 6)
    values = field(p.centroids * np.array([4.0 / width, 3.0 / depth, 1.0]))
    pic = planview.plan_view_png(None, p.corners, values, title_name="Floor", long_side_px=long_side)
    boxes_ok(pic)
    kinds = {lb.kind for lb in pic.labels}
    assert {"title", "tick", "legend"} <= kinds
    texts = [lb.text for lb in pic.labels]
    assert "Floor: illuminance [lx]" in texts
    assert any(t.startswith("U0 = min/mean = ") for t in texts) and any(t.startswith("Ud = ") for t in texts)


def test_isolux_labels_sit_on_their_lines_at_round_values():
    p = rectangle_patches(4.0, 3.0, 0.25)
    values = lamp_field(p.centroids)
    pic = planview.plan_view_png(None, p.corners, values, title_name="Floor")
    iso = [lb for lb in pic.labels if lb.kind == "isolux"]
    assert len(iso) >= len(pic.levels) - 1 >= 3
    step = np.diff(pic.levels).min()
    assert np.allclose(np.diff(pic.levels), step)
    assert step / 10 ** np.floor(np.log10(step)) in (1, 2, 5)
    x0, y0 = pic.map_box[:2]
    for lb in iso:
        level = float(lb.text)
        assert level in pic.levels
        bx0, by0, bx1, by1 = lb.box
        f = pic.field[by0 - y0:by1 - y0, bx0 - x0:bx1 - x0]
        assert np.nanmin(f) <= level <= np.nanmax(f)  # the line passes under its label


def test_isolux_labels_avoid_what_is_already_placed():
    """Three vertical lines in a 400 x 300 map; a box covering the map's upper two thirds: every
    label goes below it (with nothing placed, they sit mid-height, away from the map's edges)."""
    centre = []
    for x in (100, 200, 300):
        m = np.zeros((300, 400), bool)
        m[:, x - 1:x + 1] = True
        centre.append(m)
    free = planview.line_label_boxes(centre, ["10", "20", "30"], 18, (0, 0, 400, 300), [])
    assert len(free) == 3 and all(60 < (b[1] + b[3]) / 2 < 240 for _, _, b in free)
    blocked = planview.line_label_boxes(centre, ["10", "20", "30"], 18, (0, 0, 400, 300), [(0, 0, 400, 200)])
    assert len(blocked) == 3 and all(b[1] >= 200 for _, _, b in blocked)
    assert not planview.line_label_boxes(centre, ["10", "20", "30"], 18, (0, 0, 400, 300), [(0, 0, 400, 290)])


def test_a_close_grid_gets_smaller_values_that_still_do_not_touch():
    x, y = np.meshgrid(np.linspace(0.1, 3.9, 28), np.linspace(0.1, 2.9, 12))  # 0.14 m apart, ~38 px
    pts = np.stack([x.ravel(), y.ravel(), np.zeros(x.size)], 1)
    values = 100 + 50 * np.sin(pts[:, 0]) * np.cos(pts[:, 1])
    pic = planview.value_chart_png(None, pts, values, title_name="Close")
    assert pic.kind == "chart"
    printed = [lb for lb in pic.labels if lb.kind == "value"]
    # a smaller size than the 20 px base: every value narrower than it would print there
    assert all(lb.box[2] - lb.box[0] < glyphs.text_image(lb.text, 20).width for lb in printed)
    boxes_ok(pic)


def test_text_prints_at_least_12_px_high():
    p = rectangle_patches(4.0, 3.0, 0.25)
    pic = planview.plan_view_png(None, p.corners, lamp_field(p.centroids), title_name="Floor")
    digits = [lb for lb in pic.labels if lb.kind in ("tick", "legend", "isolux") and re.fullmatch(r"[\d.\-]+", lb.text)]
    assert digits
    heights = [lb.box[3] - lb.box[1] for lb in digits]
    assert min(heights) >= 12


# --- value charts ----------------------------------------------------------------------------

@pytest.mark.parametrize("lo,hi,decimals", [(30, 160, 0), (30, 90, 1), (3, 9, 2)])
def test_value_chart_prints_the_input_values_where_the_points_lie(lo, hi, decimals):
    """Three significant figures for the largest value, the same decimals for all."""
    rng = np.random.default_rng(7)
    x, y = np.meshgrid(0.625 + 0.25 * np.arange(12), 0.625 + 0.25 * np.arange(8))
    pts = np.stack([x.ravel(), y.ravel(), np.full(x.size, 0.75)], 1)
    values = rng.uniform(lo, hi, len(pts))
    pic = planview.value_chart_png(None, pts, values, title_name="Workplane")
    assert pic.kind == "chart"
    boxes_ok(pic)
    printed = [lb for lb in pic.labels if lb.kind == "value"]
    assert [lb.text for lb in printed] == [f"{v:.{decimals}f}" for v in values]
    for lb, v, (px, py) in zip(printed, values, pts[:, :2]):
        assert abs(float(lb.text) - v) <= 0.5 * 10.0 ** -decimals + 1e-9
        cx = pic.map_box[0] + (px - pic.origin[0]) * pic.px_per_m
        cy = pic.map_box[1] + (pic.origin[1] - py) * pic.px_per_m
        assert abs((lb.box[0] + lb.box[2]) / 2 - cx) <= 1.0 and abs((lb.box[1] + lb.box[3]) / 2 - cy) <= 1.0
    assert "96 points" in [lb.text for lb in pic.labels]


@pytest.mark.slow
def test_a_crowded_chart_falls_back_to_the_interpolated_colours():
    x, y = np.meshgrid(np.linspace(0, 4, 41), np.linspace(0, 3, 31))
    pts = np.stack([x.ravel(), y.ravel(), np.zeros(x.size)], 1)
    values = 20 + 3 * pts[:, 0] - 2 * pts[:, 1]  # linear: quarter-cell triangles reproduce it
    pic = planview.value_chart_png(None, pts, values, title_name="Dense")
    assert pic.kind == "chart colour"
    boxes_ok(pic)
    u, v = world_at_pixels(pic)
    exact = 20 + 3 * u - 2 * v
    ok = np.isfinite(pic.field)
    assert ok.mean() > 0.9  # all but the half-spacing border around the points
    assert np.abs(pic.field[ok] - exact[ok]).max() <= 1e-9 * 20
    # scattered points beyond max_labels: each pixel the value of its nearest point (brute force
    # here; the picture finds it on a grid of up to 2 px steps, so a point up to 2 px farther
    # than the nearest may win near the cells' borders)
    rng = np.random.default_rng(2)
    scattered = np.column_stack([rng.uniform(0, 4, 150), rng.uniform(0, 3, 150), np.zeros(150)])
    vals = rng.uniform(5, 50, 150)
    pic = planview.value_chart_png(None, scattered, vals, title_name="Scattered", max_labels=100)
    assert pic.kind == "chart colour"
    boxes_ok(pic)
    u, v = world_at_pixels(pic)
    rows, cols = np.nonzero(np.isfinite(pic.field))
    pick = rng.choice(len(rows), 300, replace=False)
    for r, c in zip(rows[pick], cols[pick]):
        d = np.hypot(scattered[:, 0] - u[r, c], scattered[:, 1] - v[r, c])
        winner = np.nonzero(vals == pic.field[r, c])[0]
        assert winner.size == 1 and d[winner[0]] <= d.min() + 2 * np.sqrt(2) / pic.px_per_m


def test_a_vertical_grid_is_charted_in_its_plane():
    z, s = np.meshgrid(np.linspace(0.5, 2.5, 5), np.linspace(0.5, 3.5, 7))
    pts = np.stack([np.zeros(z.size), s.ravel(), z.ravel()], 1)  # the wall x = 0
    nrm = np.tile([1.0, 0.0, 0.0], (len(pts), 1))
    pic = planview.value_chart_png(None, pts, 10 * pts[:, 2], normals=nrm, title_name="Wall grid")
    assert pic.view.name == "surface" and pic.view.w @ [1, 0, 0] > 0.999
    boxes_ok(pic)


# --- the font --------------------------------------------------------------------------------

def test_glyphs_match_freetype():
    """Our text against FreeType's own rendering of DejaVu Sans through PIL's full layout
    (kerning, hinting), independent of the glyph file: at stored sizes the same ink box and pixels
    up to the 4-bit quantisation (at most 1/30 per pixel) and sub-pixel pen positions; at sizes
    resampled from the 48 px master the ink box within 2 px."""
    ImageFont = pytest.importorskip("PIL.ImageFont")
    from PIL import Image, ImageDraw
    matplotlib = pytest.importorskip("matplotlib")
    from pathlib import Path
    ttf = Path(matplotlib.get_data_path()) / "fonts" / "ttf" / "DejaVuSans.ttf"
    for size in (12, 20, 30, 36, 60):
        for text in ("Floor: illuminance [lx]", "Ud = 0.57 AV", "1234567890"):
            im = Image.new("L", (size * len(text) + 20, 3 * size), 0)
            ImageDraw.Draw(im).text((10, 2 * size), text, font=ImageFont.truetype(str(ttf), size), fill=255,
                                    anchor="ls")
            a = np.asarray(im) / 255.0
            rows, cols = np.nonzero(a > 0.5 / 15)
            ref = a[rows.min():rows.max() + 1, cols.min():cols.max() + 1]
            ti = glyphs.text_image(text, size)
            if size in (12, 20):
                assert ti.alpha.shape == ref.shape
                assert (ti.left, ti.top) == (cols.min() - 10, rows.min() - 2 * size)
                assert np.abs(ti.alpha - ref).mean() <= 0.05
            else:
                assert abs(ti.width - ref.shape[1]) <= 2 and abs(ti.height - ref.shape[0]) <= 2
                assert abs(ti.top - (rows.min() - 2 * size)) <= 1


def test_unknown_characters_print_as_a_question_mark():
    assert np.array_equal(glyphs.text_image("\u4e2d", 20).alpha, glyphs.text_image("?", 20).alpha)


# --- files -----------------------------------------------------------------------------------

def test_png_is_read_back_by_independent_readers(tmp_path):
    Image = pytest.importorskip("PIL.Image")
    mpimg = pytest.importorskip("matplotlib.image")
    rng = np.random.default_rng(5)
    rgb = rng.integers(0, 256, (37, 53, 3), dtype=np.uint8)
    rgb[5:20, 5:30] = (200, 10, 10)  # flat runs, where the Paeth filter matters
    data = png_bytes(rgb, dpi=160)
    im = Image.open(io.BytesIO(data))
    assert im.mode == "RGB" and np.array_equal(np.asarray(im), rgb)
    assert im.info["dpi"][0] == pytest.approx(160, abs=0.01)
    assert np.array_equal(np.round(mpimg.imread(io.BytesIO(data), format="png") * 255).astype(np.uint8), rgb)
    p = rectangle_patches(4.0, 3.0, 0.4)
    path = tmp_path / "Floor.png"
    pic = planview.plan_view_png(path, p.corners, lamp_field(p.centroids), title_name="Floor")
    im = Image.open(path)
    assert np.array_equal(np.asarray(im), pic.rgb)
    # the long side prints 190 mm (A4 inside 10 mm margins)
    assert max(pic.rgb.shape[:2]) / im.info["dpi"][0] * 25.4 == pytest.approx(190, abs=0.1)


def test_pdf_page_holds_the_image():
    """The PDF's own structure, read back here (no PDF reader is installed to check it
    independently): every cross-reference offset points at its object, the image stream inflates
    to the pixels, the page is A4 turned to the image."""
    rgb = np.random.default_rng(1).integers(0, 256, (30, 50, 3), dtype=np.uint8)
    pdf = pdf_bytes(rgb, "Floor (lx)")
    assert pdf.startswith(b"%PDF-1.4") and pdf.rstrip().endswith(b"%%EOF")
    start = int(re.search(rb"startxref\n(\d+)", pdf).group(1))
    assert pdf[start:start + 4] == b"xref"
    offsets = [int(m) for m in re.findall(rb"(\d{10}) 00000 n", pdf)]
    for i, off in enumerate(offsets, start=1):
        assert pdf[off:].startswith(f"{i} 0 obj".encode())
    length = int(re.search(rb"/Subtype /Image .*?/Length (\d+)", pdf).group(1))
    at = pdf.index(b"stream\n", pdf.index(b"/Subtype /Image")) + len(b"stream\n")
    assert zlib.decompress(pdf[at:at + length]) == rgb.tobytes()
    w, h = (float(x) for x in re.search(rb"/MediaBox \[0 0 ([\d.]+) ([\d.]+)\]", pdf).groups())
    assert (w, h) == pytest.approx((297 / 25.4 * 72, 210 / 25.4 * 72), abs=0.01)
    assert b"/Title (Floor \\(lx\\))" in pdf


def test_bad_input_is_refused_and_nothing_is_written(tmp_path):
    p = rectangle_patches(2.0, 1.0, 0.5)
    v = lamp_field(p.centroids)
    out = tmp_path / "x.png"
    bad = [dict(corners=p.corners, values=np.r_[v[:-1], np.nan]),
           dict(corners=p.corners[:, :2], values=v),
           dict(corners=p.corners, values=v[:-1]),
           dict(corners=p.corners, values=v, long_side_px=100),
           dict(corners=p.corners, values=v, scale=(5, 5)),
           dict(corners=p.corners, values=v, scale_type="CUBIC"),
           dict(corners=p.corners, values=v, view="sideways"),
           dict(corners=p.corners, values=v, colour_map="PLASMA")]
    for kw in bad:
        with pytest.raises(SolverError):
            planview.plan_view_png(out, title_name="Bad", **kw)
    with pytest.raises(SolverError):
        planview.value_chart_png(out, np.zeros((3, 2)), np.zeros(3), title_name="Bad")
    with pytest.raises(SolverError, match="does not exist"):
        planview.plan_view_png(tmp_path / "missing" / "x.png", p.corners, v, title_name="Floor")
    assert list(tmp_path.iterdir()) == []


def test_a_uniform_field_draws_no_isolux_line_and_no_nan():
    p = rectangle_patches(2.0, 1.0, 0.5)
    pic = planview.plan_view_png(None, p.corners, np.full(len(p), 42.0), title_name="Flat")
    assert len(pic.levels) == 0 and np.allclose(pic.field, 42.0)
    assert "U0 = min/mean = 1.00" in [lb.text for lb in pic.labels]


# --- building blocks -------------------------------------------------------------------------

def test_components_match_scipy():
    ndimage = pytest.importorskip("scipy.ndimage")
    rng = np.random.default_rng(11)
    for density in (0.2, 0.45, 0.6):
        mask = rng.random((60, 80)) < density
        labels, n = planview.components(mask)
        ref, n_ref = ndimage.label(mask, structure=np.ones((3, 3)))
        assert n == n_ref
        # the same partition: each of ours maps to exactly one of scipy's, and back
        pairs = np.unique(np.stack([labels[mask], ref[mask]], 1), axis=0)
        assert len(pairs) == n


@pytest.mark.parametrize("lo,hi", [(67.7, 156.0), (0.013, 0.021), (9.86, 29.7), (-3.0, 4.0)])
def test_round_levels(lo, hi):
    vals, texts = planview.round_levels(lo, hi)
    assert 3 <= len(vals) <= 12 and (vals > lo).all() and (vals < hi).all()
    assert [float(t) for t in texts] == pytest.approx(list(vals), rel=1e-12, abs=1e-12)


def test_picture_bytes_are_the_files_written(tmp_path):
    p = rectangle_patches(2.0, 1.0, 0.5)
    pic = planview.plan_view_png(tmp_path / "F.png", p.corners, lamp_field(p.centroids), title_name="F")
    assert (tmp_path / "F.png").read_bytes() == planview.picture_bytes(pic)
    planview.write_picture(tmp_path / "F.pdf", pic)
    assert (tmp_path / "F.pdf").read_bytes() == planview.picture_bytes(pic, pdf=True)
    assert pic.title == "F: illuminance"
