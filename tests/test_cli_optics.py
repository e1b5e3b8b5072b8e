"""The optics commands (brdf, hemisphere, contrast, paper): the physics.md §5 oracle through the
CLI, exit status 2 with a one-line message for bad input, and report files whose numbers match
a direct call of the analysis functions."""

from __future__ import annotations

import csv
import json
import math
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import run_cli as run

from leopol_addon.cli import main
from leopol_addon.optics.analysis import hemisphere_map, material_contrast
from leopol_addon.optics.materials import get_material

ROOT = Path(__file__).resolve().parents[1]
ORACLE = ["--theta-i", "30", "--phi-i", "0", "--theta-r", "40", "--phi-r", "150"]


def brdf_json(capsys, *argv: str) -> dict:
    rc, out, err = run(capsys, "brdf", *argv, "--json")
    assert rc == 0, err
    return json.loads(out)


# --------------------------------------------------------------------------- brdf
def test_brdf_json_oracle_aluminium(capsys):
    d = brdf_json(capsys, "--n", "1.015", "--k", "6.627", "--sigma", "0.2", *ORACLE)
    assert d["f00"] == pytest.approx(0.899412, abs=2e-6)
    assert d["dop"] == pytest.approx(0.016472, abs=2e-6)
    assert d["beta_deg"] == pytest.approx(33.6757, abs=1e-4)
    assert d["alpha_deg"] == pytest.approx(11.3078, abs=1e-4)
    m = np.array(d["mueller"])
    assert m.shape == (4, 4) and m[0, 0] == d["f00"]
    # Column 0 is the Stokes vector of unpolarized light; DOP and AoP follow from it.
    assert math.hypot(m[1, 0], m[2, 0]) / m[0, 0] == pytest.approx(d["dop"], rel=1e-12)
    assert d["aop_deg"] == pytest.approx(0.5 * math.degrees(math.atan2(m[2, 0], m[1, 0])))
    assert np.sum(m**2) == pytest.approx(4 * m[0, 0] ** 2, rel=1e-9)  # non-depolarizing
    assert m[3, 0] == 0.0 and m[0, 3] == 0.0


def test_brdf_json_oracle_glass(capsys):
    d = brdf_json(capsys, "--n", "1.5", "--k", "0", "--sigma", "0.2", *ORACLE)
    assert d["f00"] == pytest.approx(0.041872, abs=2e-6)
    assert d["dop"] == pytest.approx(0.495358, abs=2e-6)


def test_brdf_specular_closed_form(capsys):
    # θi = θr = 45°, φr = 180°: f00 = F(45°)/(4πσ²) = 1.81313 sr⁻¹ (physics.md §5).
    d = brdf_json(capsys, "--n", "1.015", "--k", "6.627", "--sigma", "0.2", "--theta-i", "45",
                  "--theta-r", "45", "--phi-r", "180")
    assert d["f00"] == pytest.approx(1.81313, abs=2e-5)
    assert d["alpha_deg"] == pytest.approx(0.0, abs=1e-6)


def test_brdf_library_material_and_options(capsys):
    al = get_material("Al")
    n, k = al.nk(550.0)
    d = brdf_json(capsys, "--material", "Al", "--wavelength", "550", *ORACLE)
    assert (d["n"], d["k"], d["sigma"]) == (pytest.approx(n), pytest.approx(k), al.sigma)
    plain = d["f00"]
    s = brdf_json(capsys, "--material", "Al", "--wavelength", "550", "--shadowing", "smith",
                  *ORACLE)
    assert 0 < s["f00"] < plain and s["dop"] == pytest.approx(d["dop"], abs=1e-12)
    g = brdf_json(capsys, "--material", "Al", "--wavelength", "550", "--diffuse", "0.5",
                  *ORACLE)
    assert g["f00"] == pytest.approx(plain + 0.5 / math.pi, rel=1e-12)
    assert g["dop"] < d["dop"]


def test_brdf_text_output(capsys):
    rc, out, _ = run(capsys, "brdf", "--n", "1.015", "--k", "6.627", "--sigma", "0.2", *ORACLE)
    assert rc == 0
    assert "f00      0.899412 sr^-1" in out and "beta = 33.6757 deg" in out


def test_brdf_backscatter_has_null_aop(capsys):
    d = brdf_json(capsys, "--n", "1.5", "--k", "0", "--sigma", "0.2", "--theta-i", "30",
                  "--theta-r", "30", "--phi-r", "0")
    assert d["dop"] == pytest.approx(0.0, abs=1e-12) and d["aop_deg"] is None


BAD = [
    (["--material", "Unobtainium"], "Unobtainium"),
    (["--material", "Al", "--wavelength", "5000"], "wavelength"),
    (["--n", "1.2", "--k", "-0.1", "--sigma", "0.2"], "k "),
    (["--n", "1.2", "--k", "1", "--sigma", "0"], "sigma"),
    (["--n", "1.2", "--k", "1", "--sigma", "-0.3"], "sigma"),
    (["--n", "1.2", "--k", "1"], "--sigma"),
    (["--n", "1.2", "--sigma", "0.2"], "--k"),
    (["--material", "Al", "--n", "1", "--k", "1", "--sigma", "0.2"], "--n"),
    (["--material", "Al", "--diffuse", "1.5"], "diffuse"),
    (["--material", "Al", "--wavelength", "nan"], "wavelength"),
]
BAD_ANGLES = [
    (["--theta-i", "95", "--theta-r", "40", "--phi-r", "0"], "theta_i"),
    (["--theta-i", "-1", "--theta-r", "40", "--phi-r", "0"], "theta_i"),
    (["--theta-i", "30", "--theta-r", "90.5", "--phi-r", "0"], "theta_r"),
    (["--theta-i", "inf", "--theta-r", "40", "--phi-r", "0"], "theta_i"),
    (["--theta-i", "30", "--theta-r", "40", "--phi-r", "nan"], "phi_r"),
    (["--theta-i", "30", "--theta-r", "40", "--phi-r", "0", "--phi-i", "inf"], "phi_i"),
]


@pytest.mark.parametrize("argv, word", BAD)
def test_brdf_bad_surface_exit_2(capsys, argv, word):
    rc, out, err = run(capsys, "brdf", *argv, *ORACLE)
    assert rc == 2 and out == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("leopol: error: ") and word in lines[0]


@pytest.mark.parametrize("argv, word", BAD_ANGLES)
def test_brdf_bad_angles_exit_2(capsys, argv, word):
    rc, _, err = run(capsys, "brdf", "--material", "Al", *argv)
    lines = err.strip().splitlines()
    assert rc == 2 and len(lines) == 1 and word in lines[0]


def test_any_finite_azimuth_is_valid(capsys):
    a = brdf_json(capsys, "--material", "Ti", "--theta-i", "30", "--phi-i", "-725",
                  "--theta-r", "40", "--phi-r", "-215")
    b = brdf_json(capsys, "--material", "Ti", "--theta-i", "30", "--phi-i", "-5",
                  "--theta-r", "40", "--phi-r", "145")
    assert a["f00"] == pytest.approx(b["f00"], rel=1e-12)
    assert a["dop"] == pytest.approx(b["dop"], rel=1e-12)


def test_exit_status_2_through_python_m(tmp_path):
    proc = subprocess.run(
        [sys.executable, "-m", "leopol_addon", "brdf", "--n", "1", "--k", "-1", "--sigma", "0.1",
         *ORACLE], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2
    assert proc.stderr.strip() == "leopol: error: k for custom must be >= 0 (got -1.0)"


@pytest.mark.parametrize("argv, word", [
    (["hemisphere", "--material", "Al", "--theta-i", "100"], "theta_i"),
    (["hemisphere", "--material", "Al", "--phi-i", "nan"], "phi_i"),
    (["hemisphere"], "no surface"),
    (["contrast", "--materials", "Al"], "two materials"),
    (["contrast", "--materials", "Al", "Mg", "--reference", "Ti"], "reference"),
    (["contrast", "--theta-i-max", "91"], "theta_i_max"),
    (["contrast", "--theta-r", "-3"], "theta_r"),
    (["contrast", "--materials", "Al", "Mg", "--wavelength", "100"], "wavelength"),
    (["paper", "--wavelength", "3000"], "wavelength"),
    # sizes refused before allocating, stating the memory needed and the limit
    (["hemisphere", "--material", "Al", "--n-theta", "100000", "--n-phi", "100000"],
     "would need ~"),
    (["hemisphere", "--material", "Al", "--n-theta", "1"], "--n-theta must be an integer in"),
    (["hemisphere", "--material", "Al", "--n-phi", "2"], "--n-phi must be an integer in"),
    (["contrast", "--theta-i-step", "1e-9"], "8.5e+10 elements would need ~"),
    (["contrast", "--theta-i-step", "5e-324"], "would need more than 1e30 bytes"),
    (["contrast", "--theta-i-step", "0"], "--theta-i-step must be in (0, inf) deg"),
    (["contrast", "--theta-i-step", "nan"], "--theta-i-step must be in (0, inf) deg"),
    (["hemisphere", "--n", "1.5", "--k", "0", "--sigma", "nan"], "--sigma must be in (0, inf)"),
    (["hemisphere", "--material", "Al", "--diffuse", "inf"], "--diffuse must be a finite"),
])
def test_report_commands_bad_input_exit_2_and_write_nothing(capsys, tmp_path, argv, word):
    out_dir = tmp_path / "out"
    rc, _, err = run(capsys, *argv, "--out", str(out_dir))
    lines = err.strip().splitlines()
    assert rc == 2 and len(lines) == 1 and word in lines[0]
    assert not out_dir.exists()


def test_allocation_message_names_the_limit(capsys, tmp_path):
    from leopol_addon.validate import default_memory_limit_bytes, format_bytes

    rc, _, err = run(capsys, "hemisphere", "--material", "Al", "--n-theta", "100000",
                     "--n-phi", "100000", "--out", str(tmp_path / "o"))
    assert rc == 2
    assert f"more than the limit of {format_bytes(default_memory_limit_bytes())}" in err
    assert "TiB" in err  # 1e10 points x 4 maps: terabytes, not the silent MemoryError


def test_brdf_reports_the_sigma_the_model_evaluates(capsys):
    """A sigma below the floor is evaluated at the floor: the output says so, and its numbers
    are those of sigma = SIGMA_FLOOR (the floor is physics, not a silent clamp)."""
    from leopol_addon.optics.spec import SIGMA_FLOOR

    tiny = brdf_json(capsys, "--n", "1.5", "--k", "0", "--sigma", "1e-12", *ORACLE)
    floor = brdf_json(capsys, "--n", "1.5", "--k", "0", "--sigma", f"{SIGMA_FLOOR!r}", *ORACLE)
    assert tiny["sigma"] == 1e-12 and tiny["sigma_effective"] == SIGMA_FLOOR
    assert floor["sigma_effective"] == SIGMA_FLOOR
    assert tiny["mueller"] == floor["mueller"]
    rc, out, _ = run(capsys, "brdf", "--n", "1.5", "--k", "0", "--sigma", "1e-12", *ORACLE)
    assert rc == 0 and f"sigma = 1e-12 (evaluated with the model's floor {SIGMA_FLOOR:g})" in out
    rc, out, _ = run(capsys, "brdf", "--n", "1.5", "--k", "0", "--sigma", "0.2", *ORACLE)
    assert rc == 0 and "floor" not in out
    assert brdf_json(capsys, "--n", "1.5", "--k", "0", "--sigma", "0.2",
                     *ORACLE)["sigma_effective"] == 0.2


def test_hemisphere_notes_a_sigma_below_the_floor(capsys, tmp_path):
    rc, out, err = run(capsys, "hemisphere", "--n", "1.5", "--k", "0", "--sigma", "1e-6",
                       "--theta-i", "30", "--n-theta", "4", "--n-phi", "5",
                       "--out", str(tmp_path / "h"))
    assert rc == 0, err
    assert "note: custom: sigma = 1e-06 is below the model's floor; evaluated with sigma = " \
           "0.005" in out


# --------------------------------------------------------------------------- report files
def read_csv(path: Path) -> list[dict[str, str]]:
    with open(path, newline="", encoding="utf-8") as fh:
        return list(csv.DictReader(fh))


def test_hemisphere_command_files_match_direct_call(capsys, tmp_path):
    rc, out, err = run(capsys, "hemisphere", "--material", "Si", "Al", "--wavelength", "550",
                       "--theta-i", "20", "50", "--n-theta", "18", "--n-phi", "25",
                       "--out", str(tmp_path))
    assert rc == 0, err
    names = {p.name for p in tmp_path.iterdir()}
    assert {"hemisphere_Si_dop.png", "hemisphere_Si_brdf.png", "hemisphere_Al_dop.png",
            "hemisphere_Al_brdf.png", "hemisphere.csv", "hemisphere.npz",
            "hemisphere.json"} == names
    for n in names:
        assert f"wrote {tmp_path / n}" in out
        if n.endswith(".png"):
            assert (tmp_path / n).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"

    rows = read_csv(tmp_path / "hemisphere.csv")
    assert list(rows[0])[:7] == ["material", "theta_i_deg", "theta_r_deg", "phi_r_deg", "dop",
                                 "brdf_sr", "aop_deg"]
    assert len(rows) == 2 * 2 * 18 * 25
    npz = np.load(tmp_path / "hemisphere.npz")
    meta = json.loads((tmp_path / "hemisphere.json").read_text())
    for mi, name in enumerate(("Si", "Al")):
        optics = get_material(name).optics(550.0)
        for ti_idx, ti in enumerate((20.0, 50.0)):
            m = hemisphere_map(optics, ti, 0.0, n_theta=18, n_phi=25)
            sel = [r for r in rows if r["material"] == name and float(r["theta_i_deg"]) == ti]
            assert len(sel) == 18 * 25
            tr = np.array([float(r["theta_r_deg"]) for r in sel]).reshape(18, 25)
            pr = np.array([float(r["phi_r_deg"]) for r in sel]).reshape(18, 25)
            dop = np.array([float(r["dop"]) for r in sel]).reshape(18, 25)
            brdf = np.array([float(r["brdf_sr"]) for r in sel]).reshape(18, 25)
            aop = np.array([float(r["aop_deg"]) for r in sel]).reshape(18, 25)
            tt, pp = m.mesh_deg()
            np.testing.assert_allclose(tr, tt)
            np.testing.assert_allclose(pr, pp)
            np.testing.assert_allclose(dop, m.dop, rtol=1e-9, atol=1e-12)
            np.testing.assert_allclose(brdf, m.brdf, rtol=1e-9, atol=1e-300)
            np.testing.assert_allclose(aop, m.aop_deg, rtol=1e-9, atol=1e-9)
            np.testing.assert_array_equal(npz["dop"][mi, ti_idx], m.dop)
            np.testing.assert_array_equal(npz["brdf_sr"][mi, ti_idx], m.brdf)
            stats = meta["statistics"][name][ti_idx]
            assert stats["theta_i_deg"] == ti
            assert stats["dop_max"] == pytest.approx(m.dop[m.lit].max())
    assert list(npz["materials"]) == ["Si", "Al"]
    assert meta["wavelength_nm"] == 550.0


def test_contrast_command_files_match_direct_call(capsys, tmp_path):
    rc, out, err = run(capsys, "contrast", "--materials", "Al", "Mg", "Ti", "--reference", "Al",
                       "--wavelength", "550", "--theta-r", "45", "--phi-r", "180",
                       "--theta-i-max", "85", "--out", str(tmp_path))
    assert rc == 0, err
    names = {p.name for p in tmp_path.iterdir()}
    assert names == {"contrast_fig4_brdf_dop.png", "contrast_fig5_contrasts.png",
                     "contrast.csv", "contrast.json"}
    direct = material_contrast([get_material(n).optics(550.0) for n in ("Al", "Mg", "Ti")],
                               "Al")
    rows = read_csv(tmp_path / "contrast.csv")
    assert len(rows) == 3 * 86
    for name in ("Al", "Mg", "Ti"):
        sel = [r for r in rows if r["material"] == name]
        np.testing.assert_allclose([float(r["theta_i_deg"]) for r in sel], np.arange(86.0))
        np.testing.assert_allclose([float(r["brdf_sr"]) for r in sel], direct.brdf[name],
                                   rtol=1e-9)
        np.testing.assert_allclose([float(r["dop"]) for r in sel], direct.dop[name], rtol=1e-9)
        if name == "Al":
            assert all(r["delta_pct"] == "nan" for r in sel)
        else:
            np.testing.assert_allclose([float(r["delta_pct"]) for r in sel],
                                       direct.delta_pct[name], rtol=1e-9)
    record = json.loads((tmp_path / "contrast.json").read_text())
    assert record["reference"] == "Al"
    np.testing.assert_allclose(record["c_p"]["Ti"], direct.c_p["Ti"], rtol=1e-12)
    peak, where = direct.max_delta("Ti")
    assert record["max_delta"]["Ti"] == {"delta_pct": pytest.approx(peak), "theta_i_deg": where}
    assert f"Ti: max delta = {peak:.2f} %" in out


def test_contrast_json_uses_null_for_masked_values(capsys, tmp_path):
    rc, _, err = run(capsys, "contrast", "--materials", "Al", "Ti", "--theta-r", "45",
                     "--phi-r", "0", "--theta-i-max", "60", "--theta-i-step", "5",
                     "--out", str(tmp_path))
    assert rc == 0, err
    text = (tmp_path / "contrast.json").read_text()
    assert "NaN" not in text and "Infinity" not in text
    record = json.loads(text)
    ti = record["theta_i_deg"]
    at = ti.index(45.0)  # exact backscatter: P_Ti = 0
    assert record["c_p"]["Ti"][at] is None and record["masked"]["Ti"][at] is True
    # masked exactly where the mask rule says (P below its floor, or B at or below 1e-6 of the
    # material's peak BRDF — here also theta_i = 60°, where B_Ti is ~7e-9 sr^-1), and null
    # exactly where masked
    floor, p_floor = record["brdf_floors_sr"]["Ti"], record["dop_floor"]
    want = [b <= floor or p < p_floor
            for b, p in zip(record["brdf_sr"]["Ti"], record["dop"]["Ti"], strict=True)]
    assert record["masked"]["Ti"] == want and want[at]
    assert [v is None for v in record["delta_pct"]["Ti"]] == want


@pytest.fixture(scope="module")
def paper_run(tmp_path_factory):
    out_dir = tmp_path_factory.mktemp("paper")
    rc = main(["paper", "--out", str(out_dir)])
    assert rc == 0
    return out_dir


def test_paper_writes_all_files(paper_run):
    summary = json.loads((paper_run / "summary.json").read_text())
    for name in summary["files"]:
        assert (paper_run / name).is_file(), name
    for name in ("summary.md", "hemisphere_Si_dop.png", "hemisphere_Al_dop.png",
                 "contrast_fig5_contrasts.png", "hemisphere.csv", "contrast.csv"):
        assert name in summary["files"]
    assert not [p for p in paper_run.iterdir() if ".tmp" in p.name]


def test_paper_summary_numbers_match_direct_calls(paper_run):
    summary = json.loads((paper_run / "summary.json").read_text())
    claims = {c["key"]: c for c in summary["claims"]}
    assert set(claims) == {"symmetry", "dop_rises_with_theta_i", "dop_ranges", "contrast_gain"}

    metals = [get_material(n).optics(550.0) for n in ("Al", "Mg", "Ti")]
    peak, where = material_contrast(metals, "Al").max_delta("Ti")
    gain = claims["contrast_gain"]["numbers"]["Ti"]
    assert gain["max_delta_pct"] == pytest.approx(peak, rel=1e-12)
    assert gain["theta_i_at_max_deg"] == where
    assert claims["contrast_gain"]["reproduced"] == (abs(peak - 25.0) <= 10.0)

    si = get_material("Si").optics(550.0)
    al = get_material("Al").optics(550.0)
    maps = {o.name: [hemisphere_map(o, t, n_theta=90, n_phi=181) for t in (15, 30, 45, 60)]
            for o in (si, al)}
    panel_max = max(m.dop[m.lit].max() for m in maps["Si"])
    body_max = max(m.dop[m.lit].max() for m in maps["Al"])
    lo_hi = claims["dop_ranges"]["numbers"]
    assert lo_hi["panel"][1] == pytest.approx(panel_max, rel=1e-12)
    assert lo_hi["body"][1] == pytest.approx(body_max, rel=1e-12)
    assert claims["dop_ranges"]["reproduced"] == (
        abs(panel_max - 0.9) <= 0.1 and abs(body_max - 0.1) <= 0.05
        and lo_hi["panel"][0] <= 0.05 and lo_hi["body"][0] <= 0.05)
    rises = claims["dop_rises_with_theta_i"]["numbers"]
    for name, ml in maps.items():
        np.testing.assert_allclose(rises[name]["dop_max"], [m.dop[m.lit].max() for m in ml])
    asym = claims["symmetry"]["numbers"]["max_abs_asymmetry"]
    for name, ml in maps.items():
        direct = max(np.abs(m.dop - m.dop[:, ::-1])[m.lit & m.lit[:, ::-1]].max() for m in ml)
        assert asym[name] == pytest.approx(direct, abs=1e-15)
        assert claims["symmetry"]["reproduced"] == (max(asym.values()) <= 1e-9)


def test_paper_summary_markdown_states_claims_and_verdicts(paper_run):
    text = (paper_run / "summary.md").read_text()
    summary = json.loads((paper_run / "summary.json").read_text())
    table = [ln for ln in text.splitlines() if ln.startswith("| ") and "reproduced" in ln]
    assert len(table) == 4
    for row, claim in zip(table, summary["claims"], strict=True):
        assert row.endswith(f"| **{claim['verdict']}** |")
        assert len(re.findall(r"(?<!\\)\|", row)) == 6  # 5 cells: no unescaped pipe inside
    assert "0–0.9" in text and "nearly 25 %" in text


def test_reports_without_matplotlib_write_numbers_and_say_so(tmp_path, monkeypatch):
    """The Debian Blender binary's Python has no matplotlib: numbers are still written."""
    from leopol_addon.errors import LeopolError
    from leopol_addon.io.reports import write_contrast_report, write_hemisphere_report

    monkeypatch.setitem(sys.modules, "leopol_addon.io.plots", None)  # import now fails
    metals = [get_material(n).optics(550.0) for n in ("Al", "Ti")]
    with pytest.warns(RuntimeWarning, match="matplotlib"):
        files = write_contrast_report(metals, "Al", tmp_path, theta_i_deg=[0.0, 30.0])
    assert [p.name for p in files] == ["contrast.csv", "contrast.json"]
    assert json.loads(files[-1].read_text())["plots"].startswith("skipped")
    with pytest.raises(LeopolError, match="matplotlib"):
        write_hemisphere_report(metals, [30.0], tmp_path / "h", plots=True)
    monkeypatch.undo()
    files = write_hemisphere_report(metals, [30.0], tmp_path / "h", plots=False, n_theta=6,
                                    n_phi=7)
    assert not any(p.suffix == ".png" for p in files)
    assert json.loads((tmp_path / "h" / "hemisphere.json").read_text())["plots"] == \
        "plots disabled"
