"""Far-field photometry (solver/solves/photometry.py) against closed forms and an independent method.

References and tolerances:
- Pixel noise: a view counts pixel centres inside the silhouette; with the grid offset varying from
  view to view (ortho.py) the count is unbiased and its error per view is a few edge pixels. Measured
  on a 10 cm sphere: std of I over directions 0.39 % at n = 32, 0.14 % at 64, 0.065 % at 128 (facets
  included). Per-direction tolerances below are 1 % of I_max at n = 64 (7 sigma), flux tolerances
  0.2 % (the flux averages hundreds of views).
- Facets: a regular 64-gon's projected width varies by 1 - cos(pi / 64) = 0.12 %; icosphere level 3
  scaled to the sphere's area: projected area within 0.3 % of pi r^2 (closed_forms.sphere_mesh).
- Quadrature (flux_integral): exact for I = a + b cos(gamma); for the cylinder's sin(gamma) term,
  piecewise linear in cos(gamma) at 5 degrees is within 0.1 % (measured here; IES LM-63 zonal rule).
"""
from __future__ import annotations

import numpy as np
import pytest

from solver import SolverError, mesh_from_arrays
from solver.core.lamps import spiral_cfl
from solver.solves.escape import compute_escape
from solver.solves.photometry import (beam_angle, compute_photometry, flux_integral, type_c_angles,
                                      type_c_direction)
from references.closed_forms import cylinder_mesh, disk_mesh, sphere_mesh

FLUX = 1000.0


def _mesh(vt, name="lamp"):
    return mesh_from_arrays(*vt, name=name)[0]


def _box(size, rot=np.eye(3)):
    """Closed box with outward normals, half sizes size/2, rotated by rot."""
    s = np.asarray(size) / 2.0
    v = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], float) * s
    quads = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    t = []
    for a, b, c, d in quads:
        t += [(a, b, c), (a, c, d)]
    return _mesh((v @ rot.T, np.array(t)), "box")


def _rot(axis, deg):
    a = np.radians(deg)
    c, s = np.cos(a), np.sin(a)
    i, j = {"x": (1, 2), "y": (2, 0), "z": (0, 1)}[axis]
    r = np.eye(3)
    r[i, i], r[i, j], r[j, i], r[j, j] = c, -s, s, c
    return r


def test_type_c_convention():
    # Type C (ANSI/IES LM-63, as Radiance's source.cal): gamma 0 = nadir (-z), C0 = +x, C90 = +y, gamma 180 = +z
    np.testing.assert_allclose(type_c_direction(0.0, 0.0), [0, 0, -1], atol=1e-15)
    np.testing.assert_allclose(type_c_direction(0.0, 90.0), [1, 0, 0], atol=1e-15)
    np.testing.assert_allclose(type_c_direction(90.0, 90.0), [0, 1, 0], atol=1e-15)
    np.testing.assert_allclose(type_c_direction(270.0, 45.0), [0, -np.sqrt(0.5), -np.sqrt(0.5)], atol=1e-15)
    c, g = type_c_angles(type_c_direction(123.0, 37.0))
    assert abs(c - 123.0) < 1e-9 and abs(g - 37.0) < 1e-9


def test_flux_integral_exact_for_linear_in_cos():
    g = np.arange(0, 181, 10.0)
    table = np.tile(3.0 + 2.0 * np.cos(np.radians(g)), (8, 1))  # integral 4 pi a
    assert abs(flux_integral(g, table) - 4 * np.pi * 3.0) < 1e-12
    disk = np.tile(np.maximum(np.cos(np.radians(g)), 0.0), (4, 1))  # integral pi I0
    assert abs(flux_integral(g, disk) - np.pi) < 1e-12


@pytest.mark.slow
def test_sphere_lamp_is_isotropic():
    lamp = _mesh(sphere_mesh((0.3, -0.2, 1.0), 0.04, 3, scale="area"))
    r = compute_photometry(lamp, method="zbuffer", flux_lm=FLUX, c_step_deg=30, gamma_step_deg=10, resolution=64)
    ref = FLUX / (4 * np.pi)
    assert np.abs(r.intensity_cd / ref - 1).max() < 0.01
    assert abs(r.flux_out / FLUX - 1) < 0.002 and abs(r.efficiency - 1) < 0.002
    assert r.symmetry == "rotational" and r.unit == "cd"
    assert r.beam_angle_deg is None  # never falls to 50 %
    np.testing.assert_allclose(r.photometric_centre, [0.3, -0.2, 1.0], atol=1e-3)


@pytest.mark.slow
def test_flat_disk_cosine_one_sided():
    rad = 0.05
    lamp = _mesh(disk_mesh((0, 0, 0), (0, 0, -1), rad, 64))  # faces down, emits from the front only
    r = compute_photometry(lamp, method="zbuffer", flux_w=10.0, c_step_deg=15, gamma_step_deg=5, resolution=64)
    i0 = 10.0 / np.pi  # L A = (Phi / (pi A)) A
    g = np.radians(r.gamma_angles_deg)
    ref = i0 * np.maximum(np.cos(g), 0.0)
    assert r.unit == "W/sr"
    assert np.abs(r.intensity_cd - ref[None, :]).max() < 0.01 * i0
    assert np.all(r.intensity_cd[:, r.gamma_angles_deg > 90] == 0.0)  # the back does not emit
    assert abs(r.flux_out / 10.0 - 1) < 0.002
    assert r.symmetry == "rotational"
    assert abs(r.beam_angle_deg - 120.0) < 1.0  # cos = 0.5 at 60 degrees either side


@pytest.mark.slow
def test_capped_cylinder():
    rad, h, seg = 0.02, 0.06, 64
    lamp = _mesh(cylinder_mesh((0, 0, -h / 2), (0, 0, h / 2), rad, seg, scale="perimeter"))
    r = compute_photometry(lamp, method="zbuffer", flux_lm=FLUX, c_step_deg=15, gamma_step_deg=5, resolution=64)
    area = float(mesh_area(lamp))
    L = FLUX / area / np.pi
    cap = 0.5 * seg * (rad * np.pi / (seg * np.sin(np.pi / seg))) ** 2 * np.sin(2 * np.pi / seg)
    g = np.radians(r.gamma_angles_deg)
    ref = L * (2 * rad * h * np.sin(g) + cap * np.abs(np.cos(g)))  # cylinder with caps: Lambert's cosine law per face
    assert np.abs(r.intensity_cd - ref[None, :]).max() < 0.01 * ref.max()
    assert abs(r.flux_out / FLUX - 1) < 0.002


def mesh_area(m):
    c = m.corners
    return 0.5 * np.linalg.norm(np.cross(c[:, 1] - c[:, 0], c[:, 2] - c[:, 0]), axis=1).sum()


@pytest.mark.slow
def test_rotated_box_orientation():
    """A bar along x, tilted (Ry 20, then Rz 30), closed and convex: each pair of opposite faces
    shows one face, I(d) = L (A_1 |d.e1| + A_2 |d.e2| + A_3 |d.e3|), e_k the bar's rotated axes
    and A_k its face areas. A C or gamma convention error would
    rotate or mirror the table away from this: its mirror image about C0-C180 differs from it
    by 45 % of I_max. Pixels: the bar is only 8-15 pixels thick at n = 128 (pixel 1 mm), one
    mis-counted pixel row along its 12 cm edge is ~1 % of its area; measured max 1.2 % (std
    0.11 %) at n = 128, 0.34 % at 256; tolerance 2 %."""
    size = np.array([0.12, 0.03, 0.015])
    rot = _rot("z", 30.0) @ _rot("y", 20.0)
    lamp = _box(size, rot)
    r = compute_photometry(lamp, method="zbuffer", flux_lm=FLUX, c_step_deg=10, gamma_step_deg=5, resolution=128)
    faces = np.array([size[1] * size[2], size[0] * size[2], size[0] * size[1]])
    L = FLUX / (2 * faces.sum()) / np.pi
    d = type_c_direction(r.c_angles_deg[:, None], r.gamma_angles_deg[None, :])
    ref = L * (np.abs(d @ rot) * faces).sum(-1)
    assert np.abs(r.intensity_cd - ref).max() < 0.02 * ref.max()
    assert r.symmetry == "none"


@pytest.mark.slow
def test_tilted_panel_maximum_in_predicted_plane():
    # a one-sided panel facing (C, gamma) = (120, 30): the maximum is along its normal, written out
    # here by hand (not with type_c_direction, so that a wrong convention there cannot cancel out)
    normal = np.array([-0.25, 0.25 * np.sqrt(3.0), -0.5 * np.sqrt(3.0)])  # sin30 (cos120, sin120), -cos30
    lamp = _mesh(disk_mesh((0, 0, 0), normal, 0.03, 32))
    r = compute_photometry(lamp, method="zbuffer", flux_lm=FLUX, c_step_deg=10, gamma_step_deg=5, resolution=64)
    assert r.max_direction_deg == (120.0, 30.0)
    # the panel tilted in the x-z plane only (C = 0) is mirror symmetric about C0-C180
    lamp2 = _mesh(disk_mesh((0, 0, 0), (0.5, 0.0, -0.5 * np.sqrt(3.0)), 0.03, 32))
    r2 = compute_photometry(lamp2, method="zbuffer", flux_lm=FLUX, c_step_deg=10, gamma_step_deg=5, resolution=64)
    assert r2.symmetry == "bilateral" and r2.max_direction_deg == (0.0, 30.0)


def test_box_symmetries_detected_and_chosen():
    box = _box([0.08, 0.04, 0.02])
    r = compute_photometry(box, method="zbuffer", flux_lm=FLUX, c_step_deg=15, gamma_step_deg=10, resolution=48)
    assert r.symmetry == "quadrant"
    q = compute_photometry(box, method="zbuffer", flux_lm=FLUX, c_step_deg=15, gamma_step_deg=10, resolution=48,
                           symmetry="quadrant")
    assert q.decisions["directions_rendered"] < r.decisions["directions_rendered"] / 3
    assert np.abs(q.intensity_cd - r.intensity_cd).max() < 0.01 * r.max_intensity_cd


@pytest.mark.slow
def test_self_shadowing_lamp_flux_equals_escape():
    """Two independent computations of the flux leaving a self-shadowing spiral: the integral of
    the far-field table (orthographic views, this module) and escape x emitted (hemicube form
    factors from receivers on the lamp's own patches, solves/escape.py). Tolerance: 3 x the
    escape's sampling standard error plus 0.3 % for pixels and quadrature (measured on this mesh:
    photometry n 64 vs 128 differ by 4e-6, C 10 / gamma 5 vs C 5 / gamma 2.5 by 1.4e-4; escape
    hemicube 64 vs 128 by 1.4e-5)."""
    lamp = spiral_cfl(segments_per_turn=16, segments_around=8)
    r = compute_photometry(lamp, flux_lm=FLUX, c_step_deg=10, gamma_step_deg=5, resolution=64)
    e = compute_escape(lamp, resolution=64, max_samples=500)
    tol = 3 * e.standard_error + 0.003
    assert 0.5 < r.efficiency < 0.7  # it does shadow itself
    assert abs(r.efficiency - e.escape_fraction) < tol, (r.efficiency, e.escape_fraction, tol)


@pytest.mark.slow
def test_auto_method_and_analytic():
    """auto: analytic for a convex lamp (exact: the icosphere's I(d) = L sum A max(0, n . d) is
    the z-buffer's answer without pixels), the z-buffer for a lamp that shadows itself."""
    lamp = _mesh(sphere_mesh((0, 0, 0), 0.04, 3, scale="area"))
    a = compute_photometry(lamp, flux_lm=FLUX, c_step_deg=30, gamma_step_deg=10)
    z = compute_photometry(lamp, flux_lm=FLUX, c_step_deg=30, gamma_step_deg=10, method="zbuffer",
                           resolution=64)
    assert a.method == "analytic" and a.resolution is None and z.method == "zbuffer"
    assert np.abs(a.intensity_cd / z.intensity_cd - 1).max() < 0.01  # pixel noise, header
    assert abs(a.flux_out / FLUX - 1) < 1e-3  # facets and quadrature only
    spiral = spiral_cfl(segments_per_turn=8, segments_around=6)
    s = compute_photometry(spiral, flux_lm=FLUX, c_step_deg=30, gamma_step_deg=15, resolution=16)
    assert s.method == "zbuffer" and "shadow itself" in s.decisions["visibility"]


def test_occluder_blocks():
    # a disk lamp facing down with an opaque plate below it: nothing reaches the lower hemisphere
    lamp = _mesh(disk_mesh((0, 0, 0), (0, 0, -1), 0.02, 32))
    plate = _mesh(disk_mesh((0, 0, -0.01), (0, 0, 1), 0.2, 32), "plate")
    r = compute_photometry(lamp, flux_lm=FLUX, occluders=(plate,), c_step_deg=30, gamma_step_deg=10,
                           resolution=32)
    assert r.intensity_cd.max() == 0.0 and r.efficiency == 0.0


def test_beam_angle_helper():
    g = np.arange(0, 181, 1.0)
    c = np.arange(0, 360, 90.0)
    table = np.tile(np.exp(-(g / 20.0) ** 2), (4, 1))  # half at 20 sqrt(ln 2) = 16.65 degrees
    assert abs(beam_angle(c, g, table) - 2 * 20 * np.sqrt(np.log(2))) < 0.05


@pytest.mark.parametrize("kw, msg", [
    (dict(c_step_deg=7.0), "divide 360"), (dict(gamma_step_deg=0), "positive"),
    (dict(symmetry="diagonal"), "unknown symmetry"), (dict(resolution=4), "resolution"),
    (dict(c_step_deg=120.0, symmetry="quadrant"), "dividing 90"), (dict(flux_lm=None), "exactly one"),
    (dict(method="raytrace"), "unknown method"),
])
def test_bad_input(kw, msg):
    lamp = _box([0.02, 0.02, 0.02])
    args = dict(flux_lm=FLUX)
    args.update(kw)
    with pytest.raises(SolverError, match=msg):
        compute_photometry(lamp, **args)


def test_photometric_distance_of_a_disk_is_five_diameters():
    """Lambertian disk of diameter D: on its axis the inverse-square value is high by (r / d)^2
    (IES Lighting Handbook, inverse-square law), 1 % at d = 5 D; off the axis the error is smaller (measured on the
    64-point sphere: the on-axis point decides). Table and near field are both exact here (analytic,
    convex), so the only approximations are the tabulation (bilinear, 5 x 2.5 degrees: < 0.05 % for
    a cosine) and the log-linear interpolation between spheres, exact for an error ~ d^-2."""
    from solver.solves.photometry import photometric_distance
    rad = 0.05
    lamp = _mesh(disk_mesh((0, 0, 0), (0, 0, -1), rad, 64))
    r = compute_photometry(lamp, flux_lm=FLUX)
    d = photometric_distance(lamp, r, flux_lm=FLUX)
    assert d.near_method == "analytic"
    assert abs(d.photometric_distance_m / (2 * rad) - 5.0) < 0.1, d.photometric_distance_m
    assert np.all(np.diff(d.max_error) < 0)  # the error falls with distance


# ---------------------------------------------------------------------------------------------
# command line


def _cli(*args):
    import subprocess
    import sys
    from pathlib import Path
    root = Path(__file__).absolute().parent.parent
    return subprocess.run([sys.executable, "-m", "solver", "photometry", *map(str, args)], cwd=root,
                          capture_output=True, text=True, timeout=300)


def _write_box(path, size=(0.04, 0.02, 0.01)):
    from solver.formats.meshio import write_obj
    write_obj(path, _box(size))


@pytest.mark.slow
def test_cli_writes_every_file(tmp_path):
    import json
    from solver.formats.ies import expand_ies, read_ies
    from solver.formats.ldt import expand_ldt, read_ldt
    _write_box(tmp_path / "box.obj", (4, 2, 1))
    import importlib.util
    has_mpl = importlib.util.find_spec("matplotlib") is not None  # the numpy-2 test venv has none
    out = {k: tmp_path / f"o.{k}" for k in ("ies", "ldt", "png", "json") if k != "png" or has_mpl}
    r = _cli("--emitter", tmp_path / "box.obj", "--unit", "cm", "--flux-lm", 500, "--c-step", 15,
             "--gamma-step", 7.5, "--quiet", *[x for k, p in out.items() for x in (f"--{k}", p)])
    assert r.returncode == 0, r.stderr
    doc = json.loads(out["json"].read_text())
    for key in ("flux_emitted", "flux_out", "efficiency", "max_intensity_cd", "beam_angle_deg", "c_step",
                "gamma_step", "symmetry", "photometric_centre", "photometric_distance_m"):
        assert key in doc
    assert doc["symmetry"] == "quadrant" and doc["method"] == "analytic"
    # C trapezoid on the box's |cos C| terms at 15 degrees: about (dC)^2 / 12 = 0.6 % low
    assert abs(doc["efficiency"] - 1) < 0.01 and abs(doc["flux_emitted"] - 500) < 1e-9
    np.testing.assert_allclose(doc["size_m"], [0.04, 0.02, 0.01])
    assert doc["photometric_distance_m"] is not None and doc["photometric_distance_m"] > 0.045  # > its size
    ies = read_ies(out["ies"])
    assert ies.lumens_per_lamp == -1 and (ies.length, ies.width, ies.height) == (0.04, 0.02, 0.01)
    assert abs(expand_ies(ies)[2].max() - doc["max_intensity_cd"]) < 1e-5 * doc["max_intensity_cd"]
    ldt = read_ldt(out["ldt"])
    assert ldt.isym == 4 and abs(ldt.lorl - 100 * doc["efficiency"]) < 1e-3
    assert abs(expand_ldt(ldt)[2].max() - doc["max_intensity_cd"]) < 1e-5 * doc["max_intensity_cd"]
    if has_mpl:
        assert out["png"].read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    rel = _cli("--emitter", tmp_path / "box.obj", "--flux-lm", 500, "--c-step", 30, "--gamma-step", 15,
               "--relative", "--no-distance", "--quiet", "--ies", tmp_path / "rel.ies")
    assert rel.returncode == 0 and read_ies(tmp_path / "rel.ies").lumens_per_lamp == 500


@pytest.mark.slow
@pytest.mark.parametrize("args, msg", [
    (["--c-step", "7"], "divide 360"), (["--symmetry", "diagonal"], "invalid choice"),
    (["--flux-lm", "-3"], "positive"), (["--png", "{tmp}/o.jpg"], "must end in .png"),
    (["--emitter", "{tmp}/missing.obj"], "not found"),
])
def test_cli_bad_input(tmp_path, args, msg):
    _write_box(tmp_path / "box.obj")
    base = {"--emitter": str(tmp_path / "box.obj"), "--flux-lm": "100", "--ies": str(tmp_path / "o.ies")}
    extra = [a.format(tmp=tmp_path) for a in args]
    for k in list(base):
        if k in extra:
            del base[k]
    r = _cli(*[x for kv in base.items() for x in kv], *extra, "--no-distance")
    assert r.returncode == 2 and r.stderr.startswith("error: ") and msg in r.stderr, r.stderr
    assert len(r.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "o.ies").exists()


def test_cli_png_without_matplotlib(tmp_path, monkeypatch):
    import builtins
    from solver.cli import photometry as cli
    real = builtins.__import__

    def fake(name, *a, **k):
        if name.startswith("matplotlib"):
            raise ImportError(name)
        return real(name, *a, **k)
    monkeypatch.setattr(builtins, "__import__", fake)
    with pytest.raises(SolverError, match="matplotlib package"):
        cli._check_matplotlib()


def test_far_field_shortcut_serves_far_receivers():
    """Receivers beyond the photometric distance get the table look-up; against compute_irradiance
    they agree within the 1 % that distance promises (same closed-form disk as above)."""
    from solver import compute_irradiance
    from solver.solves.photometry import irradiance_with_far_field
    lamp = _mesh(disk_mesh((0, 0, 0), (0, 0, -1), 0.05, 64))
    d = np.concatenate([np.linspace(0.1, 0.45, 8), np.linspace(0.6, 3.0, 12)])
    side = np.linspace(-0.3, 0.3, len(d))
    pts = np.stack([side * d, 0.2 * side * d, -d], 1)
    nrm = np.tile([0.0, 0.1, 1.0], (len(d), 1))
    res = irradiance_with_far_field(lamp, pts, nrm, flux_lm=FLUX)
    ref = compute_irradiance(lamp, pts, nrm, flux_lm=FLUX).irradiance
    far = np.linalg.norm(pts, axis=1) >= 0.5
    assert res.decisions["far_field_receivers"] == int(far.sum()) == 12
    assert "table look-up beyond" in res.decisions["far_field"]
    assert np.abs(res.irradiance / ref - 1)[far].max() < 0.01
    np.testing.assert_allclose(res.irradiance[~far], ref[~far], rtol=1e-12)
    assert np.isnan(res.form_factor[far]).all()


def test_progress_and_cancel():
    from solver import Cancelled
    lamp = spiral_cfl(segments_per_turn=8, segments_around=6)
    seen = []
    compute_photometry(lamp, flux_lm=FLUX, c_step_deg=30, gamma_step_deg=15, resolution=16,
                       progress=lambda d, t: seen.append((d, t)))
    assert seen and seen[-1][0] == seen[-1][1]
    with pytest.raises(Cancelled):
        compute_photometry(lamp, flux_lm=FLUX, c_step_deg=30, gamma_step_deg=15, resolution=16,
                           progress=lambda d, t: False)


@pytest.mark.slow
def test_irradiance_cli_far_field(tmp_path):
    """`irradiance --far-field 0.01`: the receivers beyond the photometric distance are looked up
    (counted in the JSON decisions) and agree with the plain run within that 1 %."""
    import json
    import subprocess
    import sys
    from pathlib import Path
    from solver.formats.meshio import write_obj
    root = Path(__file__).absolute().parent.parent
    write_obj(tmp_path / "disk.obj", _mesh(disk_mesh((0, 0, 0), (0, 0, -1), 0.05, 64)))
    rows = ["x,y,z,nx,ny,nz"] + [f"{0.1 * k},0,{-z},0,0,1" for k in range(3) for z in (0.2, 0.4, 1.0, 2.0)]
    (tmp_path / "p.csv").write_text("\n".join(rows) + "\n")
    out = {}
    for tag, extra in (("plain", []), ("far", ["--far-field", "0.01"])):
        r = subprocess.run([sys.executable, "-m", "solver", "irradiance", "--emitter", str(tmp_path / "disk.obj"),
                            "--flux-lm", "1000", "--receivers", str(tmp_path / "p.csv"), "--quiet",
                            "--out", str(tmp_path / f"{tag}.csv"), "--json", str(tmp_path / f"{tag}.json"),
                            *extra], cwd=root, capture_output=True, text=True, timeout=300)
        assert r.returncode == 0, r.stderr
        out[tag] = np.loadtxt(tmp_path / f"{tag}.csv", delimiter=",", skiprows=1)[:, 6]
    doc = json.loads((tmp_path / "far.json").read_text())
    assert doc["decisions"]["far_field_receivers"] == 6  # z = 1 and 2 m (the distance is 0.5 m)
    assert np.abs(out["far"] / out["plain"] - 1).max() < 0.01
