"""The datasheet and UGR table of a luminaire with mirrors and covers (issue 21): its projected
luminous area A_p(C, gamma), the area of the backward parallel views' pixels whose ray carries
light (solves/optics.luminous_area, optics_photometry.optics_luminous_area; docs/
photometry_datasheet.md), against closed forms, and its UGR table against eulumdat-ugr.

Tolerances:
- A_p of a disk lamp behind a clear pane (transmittance_regular only: nothing reflects, the
  pane's pixels outside the disk carry nothing): the disk's projected area pi r^2 cos(gamma) (an
  equal-area polygon: exact). Bound: 5 x the area's own estimate (from the two checkerboard
  halves, as the intensity's: optics.py) plus 2 pixels: each half is a whole number of pixels, so
  the halves can agree by chance (estimate 0; measured: the actual error then below 1 pixel at
  64 to 200 px). The luminance I / A_p is tau_r M / pi exactly in every
  direction (every luminous pixel sees the lamp's front through the pane: the same pixels make
  I and A_p), to rounding 1e-9; the datasheet's luminance table (0 decimals) within 0.5 cd/m2.
- The downlight's A_p toward the nadir: its reflector's opening (everything seen through it is
  lit: the lamp, the reflector's inside, the ballast's underside), within 5 x the estimate.
- The downlight's UGR table against eulumdat-ugr on the LDT hemilux writes, its luminous opening
  set to the reflector's (a circle, no luminous sides: an LDT states no computed area) and its
  LORL to the table's own integral (eulumdat-ugr scales the zonal fluxes to the stated LORL,
  tests/test_glare.py). Each luminaire's glare term is L^2 omega / p^2 = I^2 / (A_p r^2 p^2)
  (CIE 117), so for the same intensities UGR_ours - UGR_file lies between 8 log10 of the smallest
  and the largest A_file / A_p over the directions of the glare sums (gamma 0 ... 85 degrees,
  every C); measured here, widened by eulumdat-ugr's own difference from glare.py on the same
  file (0.2: test_glare.py) and the datasheet's rounding to 0.1 (0.05).
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from references import closed_forms as cf
from solver import api
from solver.core.materials import Material, material_from_keys
from solver.core.mesh import Mesh
from solver.core.scene import Scene, SceneObject, SolveSettings
from solver.solves.optics import Luminaire, Part, compute_optics


def _mesh(v, t, name):
    return Mesh(np.asarray(v, float), np.asarray(t, np.int64), None, name)


def _disk_and_pane(r=0.05, tau=0.9):
    v, t = cf.disk_mesh(np.zeros(3), np.array([0, 0, -1.0]), r, 96)  # facing the nadir (Type C gamma 0)
    pane = _mesh([[-0.2, -0.2, -0.005], [-0.2, 0.2, -0.005], [0.2, 0.2, -0.005], [0.2, -0.2, -0.005]],
                 [[0, 1, 2], [0, 2, 3]], "pane")
    return _mesh(v, t, "lamp"), pane, material_from_keys("pane", {"transmittance_regular": tau})


def _dirs_gamma(gamma_deg, c_deg):
    g, c = np.radians(gamma_deg), np.radians(c_deg)
    return np.stack([np.sin(g) * np.cos(c), np.sin(g) * np.sin(c), -np.cos(g)], 1)


def test_disk_behind_clear_pane_luminous_area():
    lamp, pane, mat = _disk_and_pane()
    lum = Luminaire((Part("lamp", lamp, Material(), math.pi), Part("pane", pane, mat)))
    g = np.array([0.0, 20.0, 40.0, 60.0, 85.0, 120.0])
    res = compute_optics(lum, resolution=128, lamp_rays_n=1024, unit_rays_n=0, replicates=2,
                         directions=_dirs_gamma(g, 7.0 * np.arange(len(g))))
    ref = math.pi * 0.05 ** 2 * np.maximum(np.cos(np.radians(g)), 0.0)
    a, err = res.luminous_area_m2, res.luminous_area_error_m2
    pts = np.concatenate([lamp.vertices, pane.vertices])
    px = 2.0 * np.linalg.norm(pts - 0.5 * (pts.min(0) + pts.max(0)), axis=1).max() / 128  # a pixel's side
    assert (np.abs(a - ref) <= 5 * err + 2 * px * px).all(), (a, ref, err)
    assert a[-1] == 0.0 and a[:-1].min() > 0  # the lamp's unlit back: nothing luminous from above
    # every luminous pixel sees the lamp's front through the pane: L = I / A_p = tau_r M / pi
    # (the pane, 5 mm below, reaches 0.2 m out: every view ray toward the lamp up to gamma 88 degrees
    # crosses it)
    assert np.allclose(res.intensity[:-1] / a[:-1], 0.9 * math.pi / math.pi, rtol=1e-9, atol=0), res.intensity / a


def _pane_scene(tau=0.9, flux_lm=1000.0):
    lamp, pane, _ = _disk_and_pane(tau=tau)
    return Scene(objects=[SceneObject("Lamp", lamp, role="emitter", flux_lm=flux_lm),
                          SceneObject("Pane", pane, role="receiver", reflectance=0.0, transmittance_regular=tau)])


def test_datasheet_of_a_covered_disk():
    """Through the API as photometry --scene --datasheet goes: the refusal is gone, and the
    luminance table is the pane's tau_r x the lamp's L = flux / (pi^2 r^2) (0 decimals)."""
    run = api.scene_photometry(scene=_pane_scene(), settings=SolveSettings(), c_step_deg=90.0, gamma_step_deg=5.0,
                               resolution=64)
    assert run.result.method == "optics" and run.luminous_area is not None
    ds = api.photometry_datasheet(run, name="disk")
    lum = 0.9 * 1000.0 / (math.pi ** 2 * 0.05 ** 2)
    assert np.abs(np.asarray(ds.luminance_cd_m2) - lum).max() <= 0.5 + 1e-6 * lum, (ds.luminance_cd_m2, lum)
    assert "mirrors and covers" in ds.luminance_area and ds.decisions["luminous_area"] == ds.luminance_area
    assert abs(ds.lor - run.light_output_ratio) <= 1e-4  # the lamp flux is the bare lamp's output
    assert all(v is not None for row in ds.ugr for v in row)


ROOT = __import__("pathlib").Path(__file__).resolve().parents[1]


def _opening(path):
    """(rim polygon's area, its vertices' count) of the reflector's opening: its lowest ring."""
    from solver.formats.meshio import read_mesh
    v = read_mesh(path, "m").vertices
    rim = v[v[:, 2] < v[:, 2].min() + 1e-9]
    ang = np.sort(np.arctan2(rim[:, 1], rim[:, 0]))
    r = np.hypot(rim[:, 0], rim[:, 1]).mean()
    assert np.allclose(np.diff(ang), 2 * np.pi / len(rim), rtol=1e-4)  # 6 decimals in the OBJ  # a regular polygon about the axis
    return 0.5 * len(rim) * r * r * math.sin(2 * math.pi / len(rim))


def _with_opening(ldt: str, diameter_mm: float, lorl_pct: float) -> str:
    """The LDT text with its luminous opening (lines 16-21) a circle of diameter_mm, no luminous
    sides, and its LORL (line 23)."""
    lines = ldt.split("\r\n")
    lines[15:21] = [f"{diameter_mm:.4f}", "0", "0", "0", "0", "0"]
    lines[22] = f"{lorl_pct:.6f}"
    return "\r\n".join(lines)


@pytest.mark.slow
def test_downlight_luminous_area_is_its_opening():
    """Up to gamma 50 everything seen through the opening is lit (the lamp, the reflector's inside,
    the ballast's underside) and nothing outside it is: A_p = the rim polygon's area x cos(gamma)
    (beyond, the ballast's lit top shows above the reflector's rim: the UGR test measures it)."""
    from solver.solves.optics import luminaire_of
    sf = api.read_scene(ROOT / "blend_scenes" / "downlight" / "downlight.toml")
    g = np.array([0.0, 25.0, 50.0])
    res = compute_optics(luminaire_of(sf.scene), resolution=96, lamp_rays_n=1 << 16, unit_rays_n=16, replicates=2,
                         directions=_dirs_gamma(g, np.array([0.0, 10.0, 35.0])), dim_check=False)
    ref = _opening(ROOT / "blend_scenes" / "downlight" / "reflector.obj") * np.cos(np.radians(g))
    px = 2.0 * max(np.linalg.norm(o.mesh.vertices - _centre(sf.scene), axis=1).max() for o in sf.scene.objects) / 96
    a, err = res.luminous_area_m2, res.luminous_area_error_m2
    assert (np.abs(a - ref) <= 5 * err + 2 * px * px).all(), (a, ref, err, px * px)


def _centre(scene):
    pts = np.concatenate([o.mesh.vertices for o in scene.objects])
    return 0.5 * (pts.min(0) + pts.max(0))


@pytest.mark.slow
def test_downlight_ugr_against_eulumdat_ugr(tmp_path):
    pyldt = pytest.importorskip("pyldt")
    eu = pytest.importorskip("eulumdat_ugr")
    sf = api.read_scene(ROOT / "blend_scenes" / "downlight" / "downlight.toml")
    run = api.scene_photometry(scene=sf.scene, settings=sf.settings, tolerance=0.02)
    ds = api.photometry_datasheet(run, name="downlight")
    a_open = _opening(ROOT / "blend_scenes" / "downlight" / "reflector.obj")
    area = run.luminous_area
    g = area.gamma_deg <= 85.0 + 1e-9
    ratio = a_open * np.cos(np.radians(area.gamma_deg[g]))[None, :] / area.area_m2[:, g]
    lo, hi = 8 * math.log10(ratio.min()), 8 * math.log10(ratio.max())
    lor_table = run.result.flux_out / run.flux
    text = _with_opening(api.photometry_ldt_text(run, name="downlight.toml", file_name="dl.ldt"),
                         2000.0 * math.sqrt(a_open / math.pi), 100.0 * lor_table)
    (tmp_path / "dl.ldt").write_text(text, newline="")
    theirs = np.asarray(eu.UgrCalculator.compute(pyldt.LdtReader.read(str(tmp_path / "dl.ldt"))).values, float)
    ours = np.asarray([[np.nan if v is None else v for v in row] for row in ds.ugr], float)
    d = ours - theirs
    print(f"\ndownlight UGR, datasheet - eulumdat-ugr: {np.nanmin(d):+.2f} ... {np.nanmax(d):+.2f} "
          f"(area bounds {lo:+.2f} ... {hi:+.2f})")
    assert np.isfinite(ours).all()
    assert (d >= lo - 0.25).all() and (d <= hi + 0.25).all(), (d, lo, hi)


@pytest.mark.slow
def test_views_on_two_processes_give_the_same_numbers():
    """The backward views split over 2 processes (optics.views_split: whole batches, so every ray
    keeps its index and its lobe directions) give the numbers of 1 process, bit for bit: a
    semi-specular tube (spread 3 degrees, one low-discrepancy lobe direction per bounce) over a
    Lambertian floor, 40 directions at 128 px (about 12 views per batch: 4 batches)."""
    from test_optics import tube
    lum = tube(walls=material_from_keys("wall", {"specular": 0.8, "spread_deg": 3.0, "reflectance": 0.1}))
    rng = np.random.default_rng(5)
    d = rng.normal(size=(40, 3))
    d[:, 2] = np.abs(d[:, 2])
    d /= np.linalg.norm(d, axis=1)[:, None]
    kw = dict(resolution=128, lamp_rays_n=1024, unit_rays_n=4, replicates=2, directions=d)
    one, two = compute_optics(lum, **kw), compute_optics(lum, workers=2, **kw)
    for field_ in ("intensity", "intensity_error", "luminous_area_m2", "luminous_area_error_m2"):
        assert np.array_equal(getattr(one, field_), getattr(two, field_)), field_
    assert one.rays == two.rays and one.intensity.max() > 0
