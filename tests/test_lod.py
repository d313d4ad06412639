"""The emitter's level of detail (solver/formfactors/lod.py, accuracy.choose_lod): a clustered coarse
mesh for the far receivers, kept only where auto's pilot measures it within the tolerance.

References: closed forms for the clustering (a mesh whose cells hold one vertex each is itself; the
quadric point of a sphere's tangent planes lies on or just outside the sphere, Garland & Heckbert
1997; a sphere's far field is M R^2 / D^2 and its analytic form factors are exact on a convex mesh)
and, for the run, the fine mesh at focused 256 (its own change from 128 is measured in the test).
"""
import numpy as np
import pytest

from solver.core.errors import SolverError
from solver.formfactors.analytic import point_triangle_form_factors
from solver.formfactors.lod import cluster_mesh, spread_to_fine
from solver.core.lamps import ZOO, desk_grid_points
from solver.core.mesh import Mesh, triangle_geometry
from solver.solves.direct import build_context, compute_irradiance


def uv_sphere(r, nu=96, nv=48):
    """A closed outward UV sphere of radius r: nu segments around, nv rings (poles as fans)."""
    th = np.linspace(0, np.pi, nv + 1)[1:-1]
    ph = np.arange(nu) * 2 * np.pi / nu
    ring = np.stack([np.outer(np.sin(th), np.cos(ph)), np.outer(np.sin(th), np.sin(ph)),
                     np.outer(np.cos(th), np.ones(nu))], -1).reshape(-1, 3)
    v = r * np.vstack([[0, 0, 1.0], ring, [0, 0, -1.0]])
    j = np.arange(nu)
    tri = [np.stack([np.zeros(nu, int), 1 + j, 1 + (j + 1) % nu], 1)]
    for i in range(nv - 2):
        a, b = 1 + i * nu + j, 1 + i * nu + (j + 1) % nu
        tri += [np.stack([a, a + nu, b + nu], 1), np.stack([a, b + nu, b], 1)]
    base, last = 1 + (nv - 2) * nu, len(v) - 1
    tri.append(np.stack([np.full(nu, last), base + (j + 1) % nu, base + j], 1))
    return Mesh(v, np.concatenate(tri).astype(np.int64))


def far_points(radius, k=20, seed=0):
    d = np.random.default_rng(seed).normal(size=(k, 3))
    d /= np.linalg.norm(d, axis=1)[:, None]
    return radius * d, -d


def analytic_e(corners, p, n):
    _, nrm, _ = triangle_geometry(corners)
    return point_triangle_form_factors(p, n, corners, nrm).sum(1)


R = 0.05


def test_cells_holding_one_vertex_each_give_the_mesh_itself():
    """With cells far smaller than any two vertices' distance every vertex is alone in its cell, and
    the quadric point of planes through one vertex is that vertex: the same triangles, the same
    orientation, the same answer (to rounding)."""
    m = uv_sphere(R, 24, 12)
    v, t, f2c = cluster_mesh(m.vertices, m.triangles, R / 1000)
    assert len(t) == len(m.triangles) and (f2c >= 0).all() and len(np.unique(f2c)) == len(t)
    assert np.abs(v[t] - m.corners[np.argsort(f2c)]).max() < 1e-12 * R
    p, n = far_points(10 * R)
    assert np.abs(analytic_e(v[t], p, n) / analytic_e(m.corners, p, n) - 1).max() < 1e-9


@pytest.mark.slow
@pytest.mark.parametrize("cells", [10, 6, 4])
def test_clustering_keeps_a_sphere_and_its_flux(cells):
    """Cells of R / cells: (1) every coarse vertex lies in its cluster's cell, and the quadric point of
    a sphere's tangent planes lies on or outside the sphere, within R alpha^2 / 2 with alpha <= the
    cell diagonal over R: r in [R (1 - 1e-3), R (1 + 1.5 / cells^2)] (the mean vertex would lie
    inside); (2) with the fine lamp's exitance the coarse sphere sends the same far-field irradiance
    in every direction (analytic, exact on a convex mesh; the radial band above bounds the change by
    3 / cells^2 = 3 % .. 19 %; measured 0.06 % .. 0.43 %, asserted within 0.6 %): the fine lamp's
    flux reaches the outside; (3) per-fine-patch sums spread back keep their total exactly."""
    m = uv_sphere(R)
    h = R / cells
    v, t, f2c = cluster_mesh(m.vertices, m.triangles, h)
    assert len(t) < 0.4 * len(m.triangles)
    r = np.linalg.norm(v, axis=1)
    assert r.min() >= R * (1 - 1e-3) and r.max() <= R * (1 + 1.5 / cells ** 2)
    p, n = far_points(50 * R)
    fine, coarse = analytic_e(m.corners, p, n), analytic_e(v[t], p, n)
    assert np.abs(fine * 2500 - 1).max() < 2e-3  # the fine mesh is the sphere: E / M = (R / D)^2
    assert np.abs(coarse / fine - 1).max() < 0.006
    vals = np.random.default_rng(1).random(len(t))
    fine_areas = triangle_geometry(m.corners)[2]
    spread = spread_to_fine(vals, f2c, fine_areas)
    assert spread.sum() == pytest.approx(vals.sum(), rel=1e-12) and (spread[f2c < 0] == 0).all()


def reference(lamp, p, n):
    runs = [compute_irradiance(lamp, p, n, exitance_w_m2=1.0, method="focused", resolution=res).irradiance
            for res in (128, 256)]
    return runs[1], float(np.sqrt(np.mean((runs[0] / runs[1] - 1) ** 2)))


@pytest.mark.slow
def test_lod_on_a_fine_lamp_is_measured_within_the_tolerance():
    """spiral_3t_p22_open_fine (19,488 triangles) over a 10 x 11 desk 0.5 m below and 3 receivers near
    the lamp, auto at 0.005: the far receivers get a coarse mesh (decided and reported), the near
    ones the fine mesh (the same hemicube answer as without LOD, to rounding). Against the fine
    mesh at focused 256 (its change from 128 < 0.1 %, so its own error is ~0.04 %) on every third
    desk point: the true RMS error is within the tolerance, the estimate bounds it (>= 1x, <= 3x),
    and the LOD run differs from the run without LOD by no more than the estimate."""
    lamp = ZOO["spiral_3t_p22_open_fine"]()
    p, n = desk_grid_points(nx=10, ny=11)
    ctx = build_context(lamp)
    dirs = np.array([[1.0, 0, 0], [0, -0.6, -0.8], [-0.7, 0.7, 0.1]])
    dirs /= np.linalg.norm(dirs, axis=1)[:, None]
    pn, nn = ctx.offset + (ctx.radius + 0.01) * dirs, -dirs
    pts, nrm = np.vstack([p, pn]), np.vstack([n, nn])
    on = compute_irradiance(lamp, pts, nrm, exitance_w_m2=1.0, tolerance=0.005)
    off = compute_irradiance(lamp, pts, nrm, exitance_w_m2=1.0, tolerance=0.005, emitter_lod=False)
    lod = on.decisions["emitter_lod"]
    assert lod["used"] and lod["coarse_triangles"] < 0.5 * lod["fine_triangles"] == 0.5 * 19488
    assert on.decisions["emitter_lod_receivers"] == 110 and on.decisions["hemicube_receivers"] == 3
    assert "emitter level of detail" in on.error_estimate["method"]
    assert "emitter_lod" not in off.decisions
    assert np.abs(on.irradiance[110:] / off.irradiance[110:] - 1).max() < 1e-12  # near: the fine mesh
    d = on.irradiance[:110] / off.irradiance[:110] - 1
    assert 0 < np.sqrt(np.mean(d ** 2)) <= on.error_estimate["rms"]
    k = slice(0, 110, 3)
    ref, change = reference(lamp, p[k], n[k])
    assert change < 0.001
    true = float(np.sqrt(np.mean((on.irradiance[k] / ref - 1) ** 2)))
    assert true <= 0.005 and true <= on.error_estimate["rms"] <= 3 * true + change
    # the fine lamp's exitance on the coarse mesh: its area is not the fine area, and what the
    # receivers get is the fine run's answer, not that answer scaled by the area ratio
    assert on.patch_irradiance_sum.sum() == pytest.approx(on.irradiance.sum(), rel=1e-9)
    assert on.form_factor == pytest.approx(on.irradiance, rel=1e-12)


@pytest.mark.slow
def test_small_lamps_hand_settings_and_non_uniform_emitters_keep_the_fine_mesh():
    p, n = desk_grid_points(nx=10, ny=11)
    small = compute_irradiance(ZOO["stick_2u_open_coarse"](), p, n, exitance_w_m2=1.0, tolerance=0.005)
    assert small.decisions["emitter_lod"]["used"] is False and "triangles" in small.decisions["emitter_lod"]["why"]
    lamp = ZOO["spiral_2p5"]()
    few = compute_irradiance(lamp, p[:20], n[:20], exitance_w_m2=1.0, tolerance=0.005)
    assert few.decisions["emitter_lod"]["used"] is False and "far receivers" in few.decisions["emitter_lod"]["why"]
    hand = compute_irradiance(lamp, p, n, exitance_w_m2=1.0, method="focused", resolution=48, estimate_error=True)
    assert "emitter_lod" not in hand.decisions and "emitter_lod_receivers" not in hand.decisions
    m = np.linspace(1.0, 2.0, len(lamp.triangles))
    uneven = compute_irradiance(lamp, p, n, patch_exitance=m, tolerance=0.005)
    assert uneven.decisions["emitter_lod"]["used"] is False and "uniform" in uneven.decisions["emitter_lod"]["why"]
    matrix = compute_irradiance(lamp, p, n, exitance_w_m2=1.0, tolerance=0.005, keep_matrix=True)
    assert "emitter_lod" not in matrix.decisions and matrix.matrix.shape == (110, len(lamp.triangles))
    with pytest.raises(SolverError, match="emitter_lod"):
        compute_irradiance(lamp, p, n, exitance_w_m2=1.0, method="hemicube", resolution=64, emitter_lod=0.003)
    with pytest.raises(SolverError, match="emitter_lod"):
        compute_irradiance(lamp, p, n, exitance_w_m2=1.0, emitter_lod=-1.0)


@pytest.mark.slow
def test_the_command_line_decides_once_and_its_workers_replay_it(tmp_path):
    """`irradiance --workers 2` on the fine lamp (written with 9 decimals, so the mesh is the same to
    1e-9 m): the parent decides the level of detail, both workers use it (their receivers summed in
    emitter_lod_receivers) and the answers are the API's, decided the same way, to 1e-6 relative
    (the written mesh's rounding moves the answers by ~1e-8)."""
    import json
    import os
    import subprocess
    import sys
    from pathlib import Path
    from solver.formats.meshio import write_obj
    root = Path(__file__).resolve().parents[1]
    lamp = ZOO["spiral_3t_p22_open_fine"]()
    write_obj(tmp_path / "lamp.obj", lamp, decimals=9)
    p, n = desk_grid_points(nx=10, ny=11)
    rows = "\n".join(",".join(f"{x:.9f}" for x in (*a, *b)) for a, b in zip(p, n))
    (tmp_path / "pts.csv").write_text("x,y,z,nx,ny,nz\n" + rows + "\n")
    proc = subprocess.run([sys.executable, "-m", "solver", "irradiance", "--emitter", "lamp.obj", "--flux-lm", "900",
                           "--receivers", "pts.csv", "--out", "r.csv", "--json", "s.json", "--workers", "2",
                           "--no-far-field", "--quiet"], cwd=tmp_path, capture_output=True, text=True,
                          timeout=300, env={**os.environ, "PYTHONPATH": str(root)})
    assert proc.returncode == 0, proc.stderr
    doc = json.loads((tmp_path / "s.json").read_text())
    assert doc["workers"] == 2
    lod = doc["decisions"]["emitter_lod"]
    assert lod["used"] and doc["decisions"]["emitter_lod_receivers"] == 110
    got = np.loadtxt(tmp_path / "r.csv", delimiter=",", skiprows=1)[:, 6]
    api = compute_irradiance(lamp, p, n, flux_lm=900.0, tolerance=0.005)
    assert api.decisions["emitter_lod"]["coarse_triangles"] == lod["coarse_triangles"]
    assert np.abs(got / api.irradiance - 1).max() < 1e-6


@pytest.mark.slow
def test_an_open_lamp_clusters_as_the_same_lamp_capped():
    """The bundled spiral with its tube ends open (a CAD export without caps) and closed: at the same
    cell the coarse mesh's error against its own fine mesh (focused 48, the 441-point desk) is the
    closed lamp's to 0.01 % (RMS and mean), because the open lamp's normal classes come from the
    surface closed by its lids (lod.cluster_mesh's lids). Without them the open rims' normals tilt
    inward and the open coarse mesh errs 0.333 % RMS, -0.117 % mean against the closed one's
    0.241 %, -0.008 % (measured), so auto's pilot refused it (1.5 x the cost per receiver)."""
    from solver.core.lamps import spiral_cfl
    p, n = desk_grid_points()
    closed, opened = spiral_cfl(), spiral_cfl(capped=False)
    probe = compute_irradiance(closed, p, n, exitance_w_m2=1.0, tolerance=0.005)
    cell = probe.decisions["emitter_lod"]["pixel_m"] * 3.0
    errs = []
    for mesh in (closed, opened):
        fine = compute_irradiance(mesh, p, n, exitance_w_m2=1.0, method="focused", resolution=48,
                                  emitter_lod=False).irradiance
        coarse = compute_irradiance(mesh, p, n, exitance_w_m2=1.0, method="focused", resolution=48,
                                    emitter_lod=cell).irradiance
        d = coarse / fine - 1
        errs.append((float(np.sqrt(np.mean(d ** 2))), float(d.mean())))
    assert abs(errs[1][0] - errs[0][0]) <= 1e-4 and abs(errs[1][1] - errs[0][1]) <= 1e-4, errs
    auto = compute_irradiance(opened, p, n, exitance_w_m2=1.0, tolerance=0.005)
    assert auto.decisions["emitter_lod"]["used"], auto.decisions["emitter_lod"]
