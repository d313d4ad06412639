"""A lamp whose own surface reflects (issue 22, item 2): photon-traced efficiency and light output
ratio on Embree (the reference), against hemilux's scene exchange, and where hemilux's time goes.

    .venv/bin/python bench/lamp_reflect.py --trace                 # the photon-traced figures (about a minute)
    .venv/bin/python bench/lamp_reflect.py --hemilux 0.5,0.8       # hemilux's efficiency (minutes each)
    .venv/bin/python bench/lamp_reflect.py --hemilux 0.5 --profile out.prof   # ... under cProfile, 1 process
    .venv/bin/python bench/lamp_reflect.py --self-rows 16,32,64    # the proposed self-exchange, prototyped
    .venv/bin/python bench/lamp_reflect.py --ortho 128:128,512:128  # the bare lamp from parallel views
    .venv/bin/python bench/lamp_reflect.py --lines 64:64,128:64,128:128  # the lamp alone by global lines
    .venv/bin/python bench/lamp_reflect.py --split 64 [--accuracy 0.005]  # the old stages, CPU per patch
    .venv/bin/python bench/lamp_reflect.py --open-lod               # why the open spiral's LOD is refused
    .venv/bin/python bench/lamp_reflect.py --trace --json bench/data/lamp_reflect.json

The lamp: solver.core.lamps.spiral_cfl() (the capped spiral, 8,224 triangles, the bundled
blend_scenes/spiral_cfl.obj), alone in a black world, its own diffuse reflectance rho. Its
efficiency is the fraction of the flux its surface emits that leaves it: eta = escaped / emitted
(with rho = 0, 1 - F_self).

Photon tracer (`PhotonTracer`, no code shared with solver/): photons leave a uniform point of the
emitting surface (a triangle chosen by its share of the flux) in a cosine-distributed direction
about its front normal (Lambertian emission), are traced by Embree 4 (embreex: nearest hit,
float32 geometry, origins offset 1e-5 bounding radii along the front normal), and at a hit on a
front side are reflected diffusely (a new cosine direction about that normal) with probability
rho of that triangle, else absorbed there; a hit on a back side is absorbed (one-sided surfaces,
as hemilux). A photon that hits nothing has escaped. Analog (no weights): every photon ends in
exactly one of the categories, so the fractions are multinomial and the standard error of each is
sqrt(p (1 - p) / N) (their sum is exactly 1: the bookkeeping closes by construction).

The luminaire (blend_scenes/luminaire/luminaire.toml: the lamp, black, in a conical reflector of
reflectance 0.8 with the ballast housing, 0.5): Phi_out = 900 lm x its escaped fraction; the bare
lamp is the lamp alone in a black world, Phi_bare = 900 lm x (1 - F_self); LOR = Phi_out /
Phi_bare (CIE e-ILV 17-29-052). The issue's photon-traced figures: 281.5 +- 0.15 lm out of the
luminaire, 537.8 lm out of the bare lamp, LOR 0.5235.

--self-rows: a prototype of the proposed fast method, built from solver/'s own item buffer
(solver.solves.radiosity.item_buffer, Cohen & Greenberg 1985) without changing solver/: the
lamp's patch-to-patch rows F_ij (each patch's hemicube over the lamp's own triangles, resolution
n; patches: the triangles, or --groups cells of them), computed once; then the exchange among the lamp's patches alone, shooting from the rows only:
the lamp's emission M A_i starts as unshot flux (so its direct light on its own patches is
M A_i F_ij through the same rows, not a second computation), received R_j = sum_i U_i F_ij,
absorbed (1 - rho) R_j, escaped sum_i U_i (1 - sum_j F_ij), U <- rho R. Every shot splits exactly
into received and escaped: the balance closes to rounding, without sampling, and identical lamps
(the same rows) absorb identical flux. Prints eta, its difference from the photon tracer, the
balance error and the seconds for the rows and the solve, per n.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
import tomllib
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(ROOT))

LUMINAIRE = ROOT / "blend_scenes" / "luminaire" / "luminaire.toml"
ISSUE = {"luminaire_out_lm": 281.5, "bare_lamp_lm": 537.8, "lor": 0.5235, "self_fraction_all": 0.402,
         "self_fraction_256": 0.361, "hemilux_lor_photometry": 0.4908, "hemilux_lor_scene": 0.5096}


def load() -> str:
    return "/".join(f"{x:.2f}" for x in os.getloadavg())


def git_commit() -> str:
    return subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--short", "HEAD"], capture_output=True,
                          text=True).stdout.strip()


# ---------------------------------------------------------------------------------------------
# the photon tracer


def _frame(n):
    a = np.where(np.abs(n[:, :1]) < 0.9, np.array([[1.0, 0, 0]]), np.array([[0, 1.0, 0]]))
    t1 = np.cross(n, a)
    t1 /= np.linalg.norm(t1, axis=1, keepdims=True)
    return t1, np.cross(n, t1)


def _cosine(n, rng):
    """Cosine-distributed unit directions about the unit normals n (Malley's method: a uniform
    point of the unit disk lifted to the hemisphere; PBRT 3rd ed. section 13.6.3)."""
    u1, u2 = rng.random(len(n)), rng.random(len(n))
    r, phi = np.sqrt(u1), 2 * np.pi * u2
    t1, t2 = _frame(n)
    return (r * np.cos(phi))[:, None] * t1 + (r * np.sin(phi))[:, None] * t2 + np.sqrt(1 - u1)[:, None] * n


class PhotonTracer:
    """Analog photon tracing in a scene of one-sided triangles (module docstring).

    corners (T, 3, 3) metres; obj (T,) object index; rho (T,) diffuse reflectance of the front;
    flux (T,) emitted flux per triangle (0 for non-emitters; uniform within a triangle)."""

    def __init__(self, corners, obj, rho, flux):
        from embreex import rtcore_scene
        from embreex.mesh_construction import TriangleMesh
        self.c = np.asarray(corners, dtype=np.float64)
        self.obj = np.asarray(obj)
        self.rho = np.asarray(rho, dtype=np.float64)
        cr = np.cross(self.c[:, 1] - self.c[:, 0], self.c[:, 2] - self.c[:, 0])
        self.area = 0.5 * np.linalg.norm(cr, axis=1)
        self.normal = cr / (2 * self.area[:, None])
        f = np.asarray(flux, dtype=np.float64)
        self.emit = np.nonzero(f > 0)[0]
        self.emit_p = f[self.emit] / f[self.emit].sum()
        lo, hi = self.c.min((0, 1)), self.c.max((0, 1))
        self.eps = 1e-5 * 0.5 * float(np.linalg.norm(hi - lo))
        self.scene = rtcore_scene.EmbreeScene()
        TriangleMesh(self.scene, self.c.astype(np.float32))
        self.n_obj = int(self.obj.max()) + 1

    def _hit(self, o, d):
        res = self.scene.run(o.astype(np.float32), d.astype(np.float32), output=1)
        return np.asarray(res["primID"]), np.asarray(res["u"], np.float64), np.asarray(res["v"], np.float64)

    def trace(self, photons, seed=0, batch=1 << 18, max_bounces=10_000):
        """Counts: escaped, front[obj], back[obj] (absorbed on front / back sides), photons."""
        out = {"escaped": 0, "front": np.zeros(self.n_obj, np.int64), "back": np.zeros(self.n_obj, np.int64),
               "photons": 0, "bounces": 0}
        for b, s in enumerate(range(0, photons, batch)):
            rng = np.random.default_rng([seed, b])
            m = min(batch, photons - s)
            k = self.emit[rng.choice(len(self.emit), size=m, p=self.emit_p)]
            a, bb = rng.random(m), rng.random(m)
            flip = a + bb > 1
            a, bb = np.where(flip, 1 - a, a), np.where(flip, 1 - bb, bb)
            n = self.normal[k]
            x = self.c[k, 0] + a[:, None] * (self.c[k, 1] - self.c[k, 0]) + bb[:, None] * (self.c[k, 2] - self.c[k, 0])
            for _ in range(max_bounces):
                if not len(x):
                    break
                d = _cosine(n, rng)
                tri, u, v = self._hit(x + self.eps * n, d)
                miss = tri < 0
                out["escaped"] += int(miss.sum())
                tri, u, v = tri[~miss], u[~miss], v[~miss]
                dd = d[~miss]
                front = np.einsum("ij,ij->i", dd, self.normal[tri]) < 0
                out["back"] += np.bincount(self.obj[tri[~front]], minlength=self.n_obj)
                reflect = front & (rng.random(len(tri)) < self.rho[tri])
                out["front"] += np.bincount(self.obj[tri[front & ~reflect]], minlength=self.n_obj)
                tri, u, v = tri[reflect], u[reflect], v[reflect]
                c = self.c[tri]
                x = c[:, 0] + u[:, None] * (c[:, 1] - c[:, 0]) + v[:, None] * (c[:, 2] - c[:, 0])
                n = self.normal[tri]
                out["bounces"] += len(tri)
            out["photons"] += m
        return out


def fractions(counts):
    """(fractions, standard errors) of escaped and per object absorbed (front + back)."""
    n = counts["photons"]
    p = {"escaped": counts["escaped"] / n}
    for k in range(len(counts["front"])):
        p[f"absorbed_{k}"] = (counts["front"][k] + counts["back"][k]) / n
    return p, {key: float(np.sqrt(v * (1 - v) / n)) for key, v in p.items()}


LAMP_KW = {}  # spiral_cfl's tessellation (--segments); empty: the bundled lamp's defaults


def the_lamp():
    from solver.core.lamps import spiral_cfl
    return spiral_cfl(**LAMP_KW)


def lamp_tracer(rho, mesh=None):
    m = the_lamp() if mesh is None else mesh
    c = m.corners
    return PhotonTracer(c, np.zeros(len(c), int), np.full(len(c), rho), _areas(c))


def _areas(c):
    return 0.5 * np.linalg.norm(np.cross(c[:, 1] - c[:, 0], c[:, 2] - c[:, 0]), axis=1)


def luminaire_tracer(toml_path=LUMINAIRE):
    """The luminaire's objects (scene file read with tomllib, meshes by formats.meshio) for the tracer;
    (tracer, names, emitted flux)."""
    from solver.formats.meshio import read_mesh
    cfg = tomllib.loads(Path(toml_path).read_text())
    cs, obj, rho, flux, names, phi = [], [], [], [], [], 0.0
    for k, o in enumerate(cfg["object"]):
        c = read_mesh(Path(toml_path).parent / o["mesh"]).corners
        cs.append(c)
        obj.append(np.full(len(c), k))
        rho.append(np.full(len(c), float(o.get("reflectance", 0.0))))
        a = _areas(c)
        f = o.get("flux_lm", 0.0)
        flux.append(f * a / a.sum())
        phi += f
        names.append(o["name"])
    return PhotonTracer(np.concatenate(cs), np.concatenate(obj), np.concatenate(rho), np.concatenate(flux)), names, phi


def trace_all(photons, seed=1):
    rows = {}
    for rho in (0.0, 0.5, 0.8):
        n_ph = 8 * photons if rho == 0 else photons  # the bare lamp of the LOR: as many as the luminaire
        t0 = time.perf_counter()
        tr = lamp_tracer(rho)
        t1 = time.perf_counter()
        cnt = tr.trace(n_ph, seed=seed)
        t2 = time.perf_counter()
        p, se = fractions(cnt)
        rows[f"lamp_rho_{rho:g}"] = {"efficiency": p["escaped"], "se": se["escaped"], "photons": n_ph,
                                     "build_s": t1 - t0, "trace_s": t2 - t1, "reflections": cnt["bounces"]}
        print(f"lamp alone, rho {rho:g}: efficiency {p['escaped']:.5f} +- {se['escaped']:.5f} ({n_ph} photons, "
              f"BVH {t1 - t0:.2f} s, tracing {t2 - t1:.2f} s; load {load()})", flush=True)
    if LAMP_KW:  # the luminaire holds the bundled lamp only
        return rows
    tr, names, phi = luminaire_tracer()
    lum_photons = 8 * photons
    t0 = time.perf_counter()
    cnt = tr.trace(lum_photons, seed=seed + 1)
    secs = time.perf_counter() - t0
    p, se = fractions(cnt)
    bare = rows["lamp_rho_0"]
    out_lm, out_se = phi * p["escaped"], phi * se["escaped"]
    bare_lm, bare_se = phi * bare["efficiency"], phi * bare["se"]
    lor = out_lm / bare_lm
    lor_se = lor * np.hypot(out_se / out_lm, bare_se / bare_lm)
    rows["luminaire"] = {"flux_lm": phi, "out_lm": out_lm, "out_se_lm": out_se, "bare_lm": bare_lm,
                         "bare_se_lm": bare_se, "lor": lor, "lor_se": lor_se, "photons": lum_photons,
                         "trace_s": secs, "self_fraction_bare": 1 - bare["efficiency"],
                         "absorbed_lm": {names[k]: phi * p[f"absorbed_{k}"] for k in range(len(names))}}
    print(f"luminaire: {out_lm:.2f} +- {out_se:.2f} lm out of {phi:g} ({lum_photons} photons, {secs:.1f} s); bare lamp "
          f"{bare_lm:.2f} +- {bare_se:.2f} lm (self fraction {1 - bare['efficiency']:.4f}); LOR {lor:.4f} +- {lor_se:.4f} "
          f"(issue: {ISSUE['luminaire_out_lm']} lm, {ISSUE['bare_lamp_lm']} lm, {ISSUE['lor']})")
    print("  absorbed: " + ", ".join(f"{k} {v:.2f} lm" for k, v in rows["luminaire"]["absorbed_lm"].items()))
    return rows


# ---------------------------------------------------------------------------------------------
# hemilux


def hemilux_efficiency(rho, workers=2, profile=None, accuracy=None):
    """solve_scene on the lamp alone (emitter, reflectance rho, 1000 lm) with SolveSettings'
    defaults and the direct stage's `accuracy` (None: fixed settings, SolveSettings' default; the
    scene command passes 0.005): (efficiency, seconds, seconds per stage, balance, decisions)."""
    from solver import Scene, SceneObject, SolveSettings, solve_scene
    scene = Scene(objects=[SceneObject("Lamp", the_lamp(), "emitter", flux_lm=1000.0, reflectance=rho)])
    settings = SolveSettings(accuracy=accuracy)
    events = []

    def progress(stage, done, total):
        events.append(("iterations" if stage.startswith("iteration") else stage, time.perf_counter()))
        return True
    t0 = time.perf_counter()
    if profile:
        import cProfile
        prof = cProfile.Profile()
        r = prof.runcall(solve_scene, scene, settings, progress, workers)
        prof.dump_stats(profile)
    else:
        r = solve_scene(scene, settings, progress=progress, workers=workers)
    t1 = time.perf_counter()
    per, prev = {}, t0
    for stage, t in events:
        per[stage] = per.get(stage, 0.0) + t - prev
        prev = t
    per["rest"] = t1 - prev
    return r.escaped_over_emitted, t1 - t0, per, {"balance_error": r.balance_error,
                                                   "balance_standard_error": r.balance_standard_error,
                                                   "iterations": r.iterations, "patches": r.patches}, r.decisions


# ---------------------------------------------------------------------------------------------
# the proposed self-exchange, prototyped on solver/'s item buffer


def _directions(k):
    """k unit vectors spread evenly over the sphere (a Fibonacci lattice; Gonzalez 2010)."""
    i = np.arange(k) + 0.5
    z = 1 - 2 * i / k
    phi = np.pi * (1 + 5 ** 0.5) * i
    r = np.sqrt(1 - z * z)
    return np.column_stack([r * np.cos(phi), r * np.sin(phi), z])


def patch_groups(mesh, group_m, normal_classes=6):
    """(T,) group of each lamp triangle: None or 0 -> every triangle its own patch; else the
    triangles whose centroids share a cubic cell of side group_m and the direction nearest their
    normal among `normal_classes` (6: the axes, as formfactors/lod.py's vertex clustering, so that
    the two sides of a gap narrower than a cell never merge; more: _directions(k), so that a patch
    spans less of a tube's circumference, where the self fraction changes fastest)."""
    from solver.core.mesh import triangle_geometry
    cen, nrm, _ = triangle_geometry(mesh.corners)
    if not group_m:
        return np.arange(len(cen))
    axes = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]], float) \
        if normal_classes == 6 else _directions(int(normal_classes))
    key = np.column_stack([np.floor((cen - cen.min(0)) / group_m).astype(np.int64), np.argmax(nrm @ axes.T, 1)])
    return np.asarray(np.unique(key, axis=0, return_inverse=True)[1]).ravel()


def self_rows(mesh, n, group_m=None, normal_classes=6, chunk=32):
    """The lamp's rows among its own patches: sparse (data, cols, rows) and row sums, from hemicube
    item buffers of resolution n over the lamp's own fine triangles (back faces culled: a closed
    lamp), one per patch, at the centroid (offset 1e-6 bounding radii along the normal) of its
    representative triangle (the member nearest the patch's area-weighted centroid); a target
    triangle's factor counts for its patch. Patches: patch_groups(mesh, group_m). Also returns
    the patches' areas and their count."""
    from solver.core.mesh import bounding_sphere, triangle_geometry
    from solver.solves.radiosity import item_buffer, targets_context
    c = mesh.corners
    cen, nrm, area = triangle_geometry(c)
    grp = patch_groups(mesh, group_m, normal_classes)
    g_n = int(grp.max()) + 1
    g_area = np.bincount(grp, weights=area, minlength=g_n)
    g_cen = np.column_stack([np.bincount(grp, weights=area * cen[:, k], minlength=g_n) for k in range(3)]) / g_area[:, None]
    d2 = ((cen - g_cen[grp]) ** 2).sum(1)
    order = np.lexsort((d2, grp))
    rep = order[np.searchsorted(grp[order], np.arange(g_n))]
    _, rad = bounding_sphere(mesh.vertices)
    pts = cen[rep] + 1e-6 * rad * nrm[rep]
    ctx = targets_context(c)
    cull = np.ones(len(c), dtype=bool)
    data, cols, lengths = [], [], []
    for s in range(0, g_n, chunk):
        f, _back = item_buffer(pts[s:s + chunk], nrm[rep[s:s + chunk]], ctx, cull, n)
        if group_m:
            f = np.stack([np.bincount(grp, weights=row, minlength=g_n) for row in f])
        rr, cc = np.nonzero(f)
        data.append(f[rr, cc])
        cols.append(cc)
        lengths.append(np.bincount(rr, minlength=len(f)))
    data, cols, lengths = np.concatenate(data), np.concatenate(cols), np.concatenate(lengths)
    rows = np.repeat(np.arange(g_n), lengths)
    return data, cols, rows, np.bincount(rows, weights=data, minlength=g_n), g_area


def self_exchange(areas, rho, data, cols, rows, rowsum, m=1.0, tol=1e-9, max_iter=1000):
    """Shooting among the lamp's patches from the rows only (module docstring): (efficiency,
    absorbed, escaped, balance error, iterations), fluxes relative to the emitted flux."""
    emitted = m * areas.sum()
    u = m * areas
    absorbed = escaped = 0.0
    it = 0
    while u.sum() > tol * emitted and it < max_iter:
        r = np.bincount(cols, weights=data * u[rows], minlength=len(u))
        escaped += float(u @ (1.0 - rowsum))
        absorbed += float(((1.0 - rho) * r).sum())
        u = rho * r
        it += 1
    residual = float(u.sum())
    return escaped / emitted, absorbed / emitted, (emitted - absorbed - escaped - residual) / emitted, it


def run_self_rows(resolutions, rhos, reference, groups=(0,), normal_classes=6):
    mesh = the_lamp()
    out = []
    for g in groups:
        for n in resolutions:
            t0, c0 = time.perf_counter(), time.process_time()
            data, cols, rows, rowsum, a = self_rows(mesh, n, g / 1000.0, normal_classes)
            t1, c1 = time.perf_counter(), time.process_time()
            f_self = float(a @ rowsum / a.sum())
            for rho in rhos:
                t2 = time.perf_counter()
                eta, absorbed, bal, it = self_exchange(a, rho, data, cols, rows, rowsum)
                t3 = time.perf_counter()
                ref = reference.get(f"lamp_rho_{rho:g}", {})
                d = eta - ref["efficiency"] if ref else float("nan")
                out.append({"resolution": n, "group_mm": g, "normal_classes": normal_classes, "patches": int(len(a)), "rho": rho, "efficiency": eta,
                            "minus_photon": d, "photon_se": ref.get("se"), "balance_error_rel": bal,
                            "iterations": it, "rows_s": t1 - t0, "rows_cpu_s": c1 - c0, "solve_s": t3 - t2,
                            "self_fraction": f_self, "nonzeros": int(len(data))})
                print(f"self rows, {len(a)} patches ({'triangles' if not g else f'cells of {g} mm, {normal_classes} normals'}), "
                      f"hemicube {n:3d}: "
                      f"F_self {f_self:.4f}; rho {rho:g}: efficiency {eta:.5f} (photon tracer {d:+.5f}), balance "
                      f"error {bal:.1e} of emitted, {it} iterations; rows {t1 - t0:.1f} s ({c1 - c0:.1f} s CPU), "
                      f"solve {t3 - t2:.3f} s; load {load()}", flush=True)
    return out


def ortho_efficiency(k, n):
    """The bare lamp's efficiency (rho = 0) from parallel views (solver.formfactors.ortho, the
    z-buffered orthographic views of the far-field table): the flux that leaves a Lambertian lamp
    of radiance L is the integral over all directions of its intensity L x (visible projected area),
    so eta = integral A_vis dw / (pi A) (Cauchy: = 1 for a convex lamp), here over k Fibonacci
    directions of weight 4 pi / k, views of n pixels across. (eta, wall s, CPU s)."""
    from solver.formfactors.ortho import visible_radiance_area
    from solver.solves.direct import build_context
    ctx = build_context(the_lamp())
    t, c = time.perf_counter(), time.process_time()
    a = visible_radiance_area(_directions(k), ctx.all_vertices, ctx.all_tri_idx, ctx.n_emit_vertices, ctx.n_emit,
                              ctx.emit_normals, np.ones(ctx.n_emit), ctx.radius, n, ctx.closed)
    return (4 * np.pi / k) * a.sum() / (np.pi * ctx.emit_areas.sum()), time.perf_counter() - t, time.process_time() - c


def lines_efficiency(k, n, rhos=(0.0, 0.5, 0.8)):
    """The lamp alone by solver's global lines (formfactors/lines.py: k hemisphere directions, each
    view serving d and -d, n pixels across the lamp; what the scene solve's lamp side and a
    reflecting lamp's rows use): each triangle's split of its light (count_ij / count_i), then
    shooting among the triangles (self_exchange) per reflectance. Returns rows of (eta per rho,
    CPU s of the lines, and the quadrature check total / expected lines, area-weighted)."""
    from solver.core.mesh import triangle_geometry
    from solver.formfactors.lines import line_transfers
    c = the_lamp().corners
    a = triangle_geometry(c)[2]
    t0 = time.process_time()
    lt = line_transfers(c, len(c), k, n)
    cpu = time.process_time() - t0
    fr = lt.fractions()
    hit = lt.dst >= 0
    rowsum = np.bincount(lt.src[hit], weights=fr[hit], minlength=len(c))
    out = {"directions": k, "pixels": n, "lines_cpu_s": cpu,
           "total_over_expected": float(np.average(lt.total / lt.expected, weights=a)),
           "back_hits": float(lt.count[lt.back].sum() / lt.count.sum())}
    for rho in rhos:
        eta, _, bal, it = self_exchange(a, rho, fr[hit], lt.dst[hit], lt.src[hit], rowsum)
        out[f"rho_{rho:g}"] = {"efficiency": eta, "balance_error_rel": bal, "iterations": it}
    return out


def stage_split(k, accuracy, seed=1):
    """CPU seconds per lamp patch of the two stages that build the lamp's self-exchange today, on k
    random patches of the lamp alone (rho 0.5), with the calls solve_scene makes: the direct stage
    (radiosity._direct_settings, then farfield.compute_irradiance_far at the patches' offset
    centroids) and the exchange's rows (radiosity.rows_job, hemicube EXCHANGE_RESOLUTION over the
    lamp's own triangles). Returns the direct settings and both per-patch costs."""
    from solver import SceneObject, SolveSettings
    from solver.core.mesh import bounding_sphere, make_patches
    from solver.solves import radiosity as R
    from solver.solves.farfield import compute_irradiance_far
    m = the_lamp()
    o = SceneObject("Lamp", m, "emitter", flux_lm=1000.0, reflectance=0.5)
    st = R.check_settings(SolveSettings(accuracy=accuracy))
    pat = make_patches(m, None)
    _, rad = bounding_sphere(m.vertices)
    pts = pat.centroids + 1e-6 * rad * pat.normals
    kw, est, _ = R._direct_settings(o, [], pts, pat.normals, st)
    sel = np.sort(np.random.default_rng(seed).choice(len(pts), k, replace=False))
    c = time.process_time()
    compute_irradiance_far(m, pts[sel], pat.normals[sel], **kw)
    t_dir = (time.process_time() - c) / k
    ctx = R.targets_context(pat.corners)
    c = time.process_time()
    R.rows_job((pts[sel], pat.normals[sel], ctx, np.ones(len(pat.corners), bool), np.zeros(len(pat.corners), int), 1,
                R.EXCHANGE_RESOLUTION, False))
    t_row = (time.process_time() - c) / k
    return {"patches": len(pts), "sampled": k, "accuracy": accuracy, "method": kw["method"],
            "resolution": kw["resolution"], "near_resolution": kw.get("near_resolution"),
            "direct_cpu_ms_per_patch": 1000 * t_dir, "rows_cpu_ms_per_patch": 1000 * t_row,
            "direct_cpu_s_all": t_dir * len(pts), "rows_cpu_s_all": t_row * len(pts)}


def open_lod_check(cell_pixels=3.0):
    """Why the open spiral's level of detail is refused (docs/benchmarks.md, speed-plan section 5): the desk
    (21 x 21, 0.5 m below) by focused 48 with the fine mesh and with the emitter LOD forced at the
    cell the closed spiral's pilot chose (cell_pixels x focused 48's pixel), for the closed spiral,
    the open one, and the open one with the vertex normals that formfactors/lod.py clusters by
    taken from the closed mesh (lod.vertex_normals patched in this process only: the rim
    vertices then see their cap, as they would see a lid). RMS and mean of coarse / fine - 1."""
    from solver.core.lamps import desk_grid_points, spiral_cfl
    from solver.formfactors import lod
    from solver.solves.direct import build_context, compute_irradiance
    p, n = desk_grid_points()
    closed, opened = spiral_cfl(), spiral_cfl(capped=False)
    probe = compute_irradiance(closed, p, n, exitance_w_m2=1.0, tolerance=0.005)
    cell = probe.decisions["emitter_lod"].get("pixel_m", 0.0) * cell_pixels
    vn_closed = lod.vertex_normals(closed.vertices, closed.triangles)
    index = {tuple(np.round(v, 12)): i for i, v in enumerate(closed.vertices)}
    off = build_context(opened).offset
    plain = lod.vertex_normals

    def capped_normals(v, t):
        out = plain(v, t)
        if len(t) == len(opened.triangles):
            idx = np.array([index.get(tuple(np.round(x + off, 12)), -1) for x in v])
            out[idx >= 0] = vn_closed[idx[idx >= 0]]
        return out
    rows = []
    for name, mesh, normals in (("closed", closed, plain), ("open", opened, plain),
                                ("open, the capped mesh's vertex normals", opened, capped_normals)):
        fine = compute_irradiance(mesh, p, n, exitance_w_m2=1.0, method="focused", resolution=48,
                                  emitter_lod=False).irradiance
        lod.vertex_normals = normals
        try:
            coarse = compute_irradiance(mesh, p, n, exitance_w_m2=1.0, method="focused", resolution=48,
                                        emitter_lod=cell).irradiance
        finally:
            lod.vertex_normals = plain
        d = coarse / fine - 1
        rows.append({"lamp": name, "cell_m": cell, "rms": float(np.sqrt(np.mean(d ** 2))), "mean": float(d.mean())})
        print(f"LOD at {cell * 1000:.2f} mm cells, {name}: coarse / fine - 1 RMS {100 * rows[-1]['rms']:.3f} %, "
              f"mean {100 * rows[-1]['mean']:+.3f} %", flush=True)
    return rows


def hemilux_rows(args, ref):
    """--hemilux: one solve per reflectance (the first under cProfile with --profile), printed."""
    rows = []
    for k, rho in enumerate(float(x) for x in args.hemilux.split(",")):
        prof = args.profile if k == 0 else None
        eta, secs, per, bal, dec = hemilux_efficiency(rho, 1 if prof else args.workers, prof, args.accuracy)
        ex = dec.get("exchange", {})
        ls = dec["emitters"]["Lamp"].get("lamp_side", {})
        r = ref.get(f"lamp_rho_{rho:g}", {})
        row = {"rho": rho, "efficiency": eta, "minus_photon": eta - r["efficiency"] if r else None,
               "seconds": secs, "stages": per, **bal, "workers": 1 if prof else args.workers,
               "direct_method": dec["emitters"]["Lamp"].get("method"), "exchange_patches": ex.get("patches"),
               "lamp_side_samples": ls.get("samples"), "profiled": bool(prof), "accuracy": args.accuracy,
               "near_resolution": dec["emitters"]["Lamp"].get("hemicube_resolution")}
        rows.append(row)
        vs = f" ({row['minus_photon']:+.5f} from the photon tracer)" if r else ""
        print(f"hemilux, rho {rho:g}: efficiency {eta:.5f}{vs}, "
              f"{secs:.1f} s on {row['workers']} process(es){' under cProfile' if prof else ''}; balance error "
              f"{bal['balance_error']:.3g} lm of 1000 (SE {bal['balance_standard_error']:.3g}); stages: "
              + ", ".join(f"{s} {t:.1f} s" for s, t in per.items()) + f"; load {load()}", flush=True)
    return rows


def diagnostics(args, run, ref):
    """--ortho, --split, --open-lod: into run, printed."""
    if args.ortho:
        run["ortho"] = []
        for kn in args.ortho.split(","):
            k, n = (int(x) for x in kn.split(":"))
            eta, wall, cpu = ortho_efficiency(k, n)
            r0 = ref.get("lamp_rho_0", {})
            run["ortho"].append({"directions": k, "pixels": n, "efficiency_rho_0": eta, "wall_s": wall, "cpu_s": cpu,
                                 "minus_photon": eta - r0["efficiency"] if r0 else None})
            vs = f" ({eta - r0['efficiency']:+.5f} from the photon tracer)" if r0 else ""
            print(f"parallel views, {k} directions x {n} pixels: bare-lamp efficiency {eta:.5f}{vs}, {wall:.1f} s "
                  f"({cpu:.1f} s CPU); load {load()}", flush=True)
    if args.lines:
        run["lines"] = []
        for kn in args.lines.split(","):
            k, n = (int(x) for x in kn.split(":"))
            row = lines_efficiency(k, n)
            run["lines"].append(row)
            parts = []
            for rho in (0.0, 0.5, 0.8):
                r = ref.get(f"lamp_rho_{rho:g}", {})
                eta = row[f"rho_{rho:g}"]["efficiency"]
                parts.append(f"rho {rho:g} {eta:.5f}" + (f" ({eta - r['efficiency']:+.5f})" if r else ""))
            print(f"global lines, {k} directions x {n} pixels: " + ", ".join(parts)
                  + f"; lines {row['lines_cpu_s']:.2f} s CPU, total / expected lines {row['total_over_expected']:.5f}, "
                  f"back hits {row['back_hits']:.1e}; load {load()}", flush=True)
    if args.split:
        run["split"] = stage_split(args.split, args.accuracy)
        sp = run["split"]
        print(f"{sp['patches']} lamp patches, accuracy {sp['accuracy']}: direct {sp['method']} {sp['resolution']} "
              f"(near hemicube {sp['near_resolution']}) {sp['direct_cpu_ms_per_patch']:.1f} ms CPU per patch "
              f"-> {sp['direct_cpu_s_all']:.0f} s; rows {sp['rows_cpu_ms_per_patch']:.1f} ms -> "
              f"{sp['rows_cpu_s_all']:.0f} s (from {sp['sampled']} patches; load {load()})", flush=True)
    if args.open_lod:
        run["open_lod"] = open_lod_check()


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--trace", action="store_true", help="the photon-traced reference figures")
    ap.add_argument("--photons", type=int, default=1_000_000,
                    help="per lamp case (the luminaire and the bare lamp, rho 0, get 8x)")
    ap.add_argument("--hemilux", default="", help="reflectances for hemilux's solve, comma-separated")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--accuracy", type=float, default=None,
                    help="the direct stage's target error (default: none, SolveSettings' fixed settings; "
                         "the scene command's default is 0.005)")
    ap.add_argument("--profile", default=None, help="cProfile the (first) hemilux solve into this file (1 process)")
    ap.add_argument("--self-rows", default="", help="hemicube resolutions for the self-exchange prototype")
    ap.add_argument("--groups", default="0", help="--self-rows' patch cells in mm, comma-separated (0: the "
                    "triangles themselves)")
    ap.add_argument("--normal-classes", type=int, default=6, help="--groups' normal directions (6: the axes)")
    ap.add_argument("--segments", default="", help="spiral_cfl(segments_per_turn, segments_around) for every "
                    "part, e.g. 22,8 (2,096 triangles) to profile a cheaper lamp of the same shape")
    ap.add_argument("--ortho", default="", help="the bare lamp's efficiency from k parallel views of n pixels: "
                    "k:n pairs, comma-separated, e.g. 128:128,512:128")
    ap.add_argument("--lines", default="", help="the lamp alone by solver's global lines, k:n pairs (k directions, "
                    "n pixels), comma-separated, e.g. 64:64,128:64,128:128")
    ap.add_argument("--split", type=int, default=0, help="CPU per patch of today's direct stage and rows, on "
                    "this many random lamp patches (at --accuracy)")
    ap.add_argument("--open-lod", action="store_true", help="the open spiral's level-of-detail check (section 5)")
    ap.add_argument("--json", type=Path, default=None, help="write (or update) the results here")
    args = ap.parse_args(argv)
    if args.segments:
        a, b = (int(x) for x in args.segments.split(","))
        LAMP_KW.update(segments_per_turn=a, segments_around=b)
    print(f"git {git_commit()}; load {load()} (1/5/15 min)")
    doc = json.loads(args.json.read_text()) if args.json and args.json.exists() else {}
    doc.setdefault("runs", [])
    run = {"command": "bench/lamp_reflect.py " + " ".join(sys.argv[1:] if argv is None else argv),
           "git_commit": git_commit(), "load_before": load(), "lamp": dict(LAMP_KW) or "spiral_cfl() defaults",
           "lamp_triangles": len(the_lamp().triangles)}
    if args.trace:
        run["photon_tracer"] = trace_all(args.photons)
    ref = run.get("photon_tracer") or next((r["photon_tracer"] for r in doc["runs"][::-1]
                                            if "photon_tracer" in r and r.get("lamp") == run["lamp"]), {})
    if args.hemilux:
        run["hemilux"] = hemilux_rows(args, ref)
    if args.self_rows:
        run["self_rows"] = run_self_rows([int(x) for x in args.self_rows.split(",")], (0.0, 0.5, 0.8), ref,
                                         [float(x) for x in args.groups.split(",")], args.normal_classes)
    diagnostics(args, run, ref)
    run["load_after"] = load()
    doc["runs"].append(run)
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(doc, indent=1) + "\n")
        print(f"wrote {args.json}")


if __name__ == "__main__":
    main()
