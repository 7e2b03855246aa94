"""Hardening (issue 15): a damaged cache heals itself, every input has a physical range, every text file
decodes or says why, the C header compiles cleanly in any use, and no reader ends in a traceback."""

import glob
import itertools
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

import pipeline
from fem import sweep as S
from fem import tables as T
from fem.driver import SolverSettings, materials_for
from fem.grids import Grid
from geometry import MeshSettings, default_opener

SMALL = Grid("small", (0.05, 1.0), (200.0, 1000.0))


def _run(cache, geom=None):
    geom = geom or default_opener()
    mats = materials_for(geom)
    stats, points = S.sweep(geom, MeshSettings(), SolverSettings(), mats, SMALL, cache)
    return T.build_dataset("opener", geom, MeshSettings(), SolverSettings(), mats, SMALL, points, stats), stats


def test_truncated_overwritten_and_foreign_cache_entries_are_recomputed_bit_for_bit(tmp_path):
    full, _ = _run(str(tmp_path / "a"))
    cache = str(tmp_path / "b")
    _run(cache)
    files = sorted(Path(cache).glob("*/*.npz"))
    assert len(files) == 4
    data = files[0].read_bytes()
    with open(files[0], "wb") as fh:  # truncated to half
        fh.write(data[: len(data) // 2])
    raw = bytearray(files[1].read_bytes())
    raw[len(raw) // 2: len(raw) // 2 + 8] = b"\xff" * 8  # a few bytes overwritten
    with open(files[1], "wb") as fh:
        fh.write(raw)
    shutil.copy(files[3], files[2])  # another point's entry in this one's place
    again, st = _run(cache)
    assert len(st.discarded) == 3 and st.computed == 3 and st.reused == 1, st.discarded
    assert any("unreadable" in m or "checksum" in m for m in st.discarded)
    assert any("foreign" in m for m in st.discarded)
    for k in T.VARIABLES:
        np.testing.assert_array_equal(again[k].values, full[k].values, err_msg=k)


def test_the_tables_command_reports_a_damaged_entry_in_one_line_and_recomputes_it(tmp_path, capsys):
    grid = tmp_path / "g.toml"
    grid.write_text("gap_mm = [0.5]\nmmf_At = [500, 1000]\n")
    argv = ["tables", "--magnet", "opener", "--grid-file", str(grid), "--workers", "1", "--out", str(tmp_path / "o"),
            "--field-points", "", "--json"]
    assert pipeline.main(argv) == 0
    capsys.readouterr()
    f = sorted(glob.glob(str(tmp_path / "o" / ".cache" / "fea" / "*" / "*.npz")))[0]
    with open(f, "r+b") as fh:
        fh.truncate(100)
    assert pipeline.main(argv) == 0
    cap = capsys.readouterr()
    warnings = [line for line in cap.err.splitlines() if line.startswith("warning:")]
    assert len(warnings) == 1 and "recomputed" in warnings[0] and "Traceback" not in cap.err


REFUSED = [
    (["static", "--magnet", "opener", "--gap-mm", "1", "--mmf-At", "500", "--mesh-scale", "100"], "--mesh-scale"),
    (["static", "--magnet", "opener", "--gap-mm", "1", "--mmf-At", "500", "--mesh-scale", "1e-3"], "--mesh-scale"),
    (["static", "--magnet", "opener", "--gap-mm", "1", "--mmf-At", "1e9"], "--mmf-At"),
    (["simulate", "--supply-V", "1e6"], "--supply-V"),
    (["simulate", "--cycles", "1000000000"], "--cycles"),
    (["simulate", "--seed", "-1"], "--seed"),
    (["simulate", "--evo-bar", "random:-1:5", "--cycles", "12"], "--evo-bar"),
    (["simulate", "--rpm", "-5"], "--rpm"),
    (["simulate", "--seat-confirm-ms", "0.5", "--hold-ms", "0.4"], "--seat-confirm-ms"),
    (["simulate", "--unseat-gap-um", "0.5"], "--unseat-gap-um"),
    (["transient", "--gap-mm", "0.5", "--voltage-V", "1e6"], "--voltage-V"),
    (["tables", "--workers", "0"], "--workers"),
    (["transient", "--small-signal", "--gap-mm", "0.5", "--bias-A", "3", "-2"], "--bias-A"),
    (["transient", "--small-signal", "--gap-mm", "0.5", "--freq-Hz", "1e6"], "--freq-Hz"),
    (["transient", "--small-signal", "--gap-mm", "9"], "--gap-mm"),
    (["identify-mechanics", "--data", "x.csv", "--k-N-per-m", "-1"], "--k-N-per-m"),
    # Python's float and int read digit-group underscores: 0_5 would be a 5 mm gap, 1_5 fifteen cycles
    (["static", "--magnet", "opener", "--gap-mm", "0_5", "--mmf-At", "500"], "--gap-mm"),
    (["simulate", "--cycles", "1_5"], "--cycles"),
]


def test_the_docs_list_every_flag_range_as_the_checker_has_it():
    """docs/commands.md's table of physical ranges against ``clapper_cli.ranges.RANGES``, row for row."""
    from clapper_cli.ranges import RANGES

    readme = (Path(__file__).parents[1] / "docs" / "commands.md").read_text(encoding="utf-8")
    for name, (lo, hi, unit, why) in RANGES.items():
        assert f"| `{name}` | {lo:g} … {hi:g} | {unit} | {why} |" in readme, name


@pytest.mark.parametrize("argv,flag", REFUSED, ids=[" ".join(a[:1] + a[-2:]) for a, _ in REFUSED])
def test_an_out_of_range_flag_is_one_line_exit_2_and_leaves_no_output_directory(tmp_path, capsys, argv, flag):
    out = tmp_path / "o"
    extra = [] if argv[0] in ("static", "identify-mechanics") else ["--out", str(out)]
    rc = pipeline.main(argv + extra)
    err = capsys.readouterr().err
    assert rc == 2 and flag in err and err.count("\n") == 1 and "Traceback" not in err, err
    assert not out.exists()


def test_a_waveform_file_beyond_the_voltage_range_is_refused(tmp_path, capsys):
    w = tmp_path / "w.csv"
    w.write_text("t_s,v_V\n0,1e6\n1e-3,1e6\n")
    rc = pipeline.main(["transient", "--gap-mm", "0.5", "--waveform", str(w), "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert rc == 2 and "voltage 1e+06 V beyond" in err and not (tmp_path / "o").exists()


def test_a_config_that_is_not_utf8_is_one_line_naming_the_byte(tmp_path, capsys):
    cfg = tmp_path / "c.toml"
    cfg.write_bytes("# r\xe9glage\n[mesh]\nscale = 1.0\n".encode("latin-1"))
    rc = pipeline.main(["static", "--magnet", "opener", "--gap-mm", "1", "--mmf-At", "5", "--config", str(cfg)])
    err = capsys.readouterr().err
    assert rc == 2 and "not UTF-8" in err and "0xe9" in err and str(cfg) in err and err.count("\n") == 1


def test_a_utf8_bom_is_accepted_in_configs_and_csv_headers(tmp_path, capsys):
    cfg = tmp_path / "c.toml"
    cfg.write_bytes(b"\xef\xbb\xbf[mesh]\nscale = 1.0\n")
    rc = pipeline.main(["static", "--magnet", "opener", "--gap-mm", "1", "--mmf-At", "5", "--config", str(cfg),
                        "--json"])
    assert rc == 0
    capsys.readouterr()
    w = tmp_path / "w.csv"
    w.write_bytes(b"\xef\xbb\xbft_s,v_V\r\n0,42\r\n1e-3,42\r\n")
    from fem.io import read_waveform

    assert read_waveform(str(w)).v_V.tolist() == [42.0, 42.0]


@pytest.mark.parametrize("over", [True, False])
def test_a_text_input_above_the_size_limit_is_refused_before_it_is_read(tmp_path, capsys, monkeypatch, over):
    """A 10^7-row CSV was a MemoryError under a 2.5 GB limit; the limit (64 MiB) is lowered to keep the file small."""
    from lpm import textfiles

    f = tmp_path / "big.csv"
    f.write_text("gap_mm,current_A,force_N\n" + "0.5,10,300\n" * 2000)  # 22 kB
    limit = f.stat().st_size - 1 if over else f.stat().st_size
    monkeypatch.setattr(textfiles.read_text, "__defaults__", ("file", limit))
    rc = pipeline.main(["validate", "--measured", str(f), "--magnet", "opener", "--tables", str(tmp_path),
                        "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err.strip().splitlines()
    if over:
        assert rc == 2 and len(err) == 1 and str(f) in err[0] and "MiB limit for a text input" in err[0], err
        assert not (tmp_path / "o").exists()
    else:  # the control: at the limit it is read (and then refused for want of tables, not for its size)
        assert rc == 2 and "limit" not in err[0] and "fea_opener.nc" in err[0], err


def _release_csv(path, x):
    t = np.arange(x.size) * 5e-5
    path.write_text("t_s,x_m\n" + "".join(f"{float(a)!r},{float(b)!r}\n" for a, b in zip(t, x, strict=True)))


def test_identify_mechanics_refuses_a_record_without_motion(tmp_path, capsys):
    f = tmp_path / "still.csv"
    _release_csv(f, np.full(400, -3e-3))
    rc = pipeline.main(["identify-mechanics", "--data", str(f), "--json"])
    cap = capsys.readouterr()
    assert rc == 2 and "too little" in cap.err and cap.out == "" and cap.err.count("\n") == 1, cap.err


def test_validate_refuses_negative_forces(tmp_path, capsys):
    f = tmp_path / "neg.csv"
    f.write_text("gap_mm,current_A,force_N\n0.5,10,-3\n")
    rc = pipeline.main(["validate", "--measured", str(f), "--magnet", "opener", "--tables", str(tmp_path),
                        "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert rc == 2 and "negative force_N" in err and "row 2" in err


# -- every reader against generated malformed files -------------------------------------------------------------
GOOD = {
    "force": "gap_mm,current_A,force_N\n0.5,10,300\n1.0,20,400\n",
    "release": None,  # generated below (needs motion)
    "waveform": "t_s,v_V\n0,42\n0.001,42\n0.002,-42\n",
    "grid": "gap_mm = [0.5, 1.0]\nmmf_At = [100, 500]\n",
    "config": "[mesh]\nscale = 1.0\n",
}


def _mutations(text: str):
    """Malformed variants of a good file: encodings, BOM, CRLF, columns, NaN/inf, empty, huge values."""
    lines = text.splitlines()
    yield "latin1", text.encode("utf-8") + "\n# \xe9\n".encode("latin-1")
    yield "utf16", text.encode("utf-16")
    yield "bom", b"\xef\xbb\xbf" + text.encode()
    yield "crlf", text.replace("\n", "\r\n").encode()
    yield "empty", b""
    yield "header_only", (lines[0] + "\n").encode()
    yield "nan", text.replace(lines[-1].split(",")[-1] if "," in lines[-1] else "1.0", "nan").encode()
    yield "inf", text.replace(lines[-1].split(",")[-1] if "," in lines[-1] else "1.0", "inf").encode()
    yield "huge", text.replace(lines[-1].split(",")[-1] if "," in lines[-1] else "1.0", "1e308").encode()
    yield "extra_column", "\n".join(r + ",7" for r in lines).encode() + b"\n"
    yield "missing_column", "\n".join(r.rsplit(",", 1)[0] for r in lines).encode() + b"\n"
    yield "binary", b"\x00\x01\x02PK\x03\x04" * 10
    yield "text_in_numbers", text.replace("0", "O").encode()


def _release_text():
    t = np.arange(400) * 5e-5
    x = -3e-3 * np.cos(2 * np.pi * 160 * t) * np.exp(-15 * t) + 2e-4
    return "t_s,x_m\n" + "".join(f"{a!r},{b!r}\n" for a, b in zip(t, x, strict=True))


def _argv(kind, path, out):
    if kind == "force":
        return ["validate", "--measured", path, "--magnet", "opener", "--solve", "--out", out, "--json"]
    if kind == "release":
        return ["identify-mechanics", "--data", path, "--json"]
    if kind == "waveform":
        return ["transient", "--gap-mm", "0.5", "--waveform", path, "--out", out, "--json"]
    if kind == "grid":
        return ["tables", "--grid-file", path, "--magnet", "opener", "--out", out, "--field-points", "", "--json"]
    return ["static", "--magnet", "opener", "--gap-mm", "1", "--mmf-At", "5", "--config", path, "--json"]


CASES = [(k, name) for k in GOOD for name, _ in _mutations(GOOD[k] or _release_text())
         if not (k in ("grid", "config") and name in ("extra_column", "missing_column", "header_only"))]


@pytest.mark.parametrize("kind,mutation", CASES, ids=[f"{k}-{m}" for k, m in CASES])
def test_readers_never_end_in_a_traceback(tmp_path, capsys, monkeypatch, kind, mutation):
    """Every malformed file is either read correctly or refused in one line with exit 2.  The commands
    that would then compute (FEA sweeps, transients, solves) are stubbed after reading: this is a test of
    the readers."""
    import clapper_cli.transient
    import clapper_cli.validate

    monkeypatch.setattr(clapper_cli.transient, "transient_stage", lambda *a, **k: {"ok": True, "cases": []})
    monkeypatch.setattr(clapper_cli.validate, "validate_stage",
                        lambda *a, **k: {"ok": True, "statistics": {}, "files": {}})
    monkeypatch.setattr(S, "sweep", lambda *a, **k: (_ for _ in ()).throw(SystemExit("read ok")))
    data = dict(_mutations(GOOD[kind] or _release_text()))[mutation]
    f = tmp_path / f"in.{'toml' if kind in ('grid', 'config') else 'csv'}"
    f.write_bytes(data)
    try:
        rc = pipeline.main(_argv(kind, str(f), str(tmp_path / "o")))
    except SystemExit as exc:  # the stubbed sweep: the grid was read and accepted
        assert str(exc) == "read ok"
        return
    cap = capsys.readouterr()
    assert "Traceback" not in cap.err
    if rc != 0:
        assert rc == 2 and cap.err.count("\n") == 1, (rc, cap.err)


# -- the C header -----------------------------------------------------------------------------------------------
def test_the_c_header_compiles_cleanly_in_two_units_using_none_one_or_all_lookups(tmp_path):
    cc = shutil.which("cc") or shutil.which("gcc")
    if cc is None:
        pytest.skip("no C compiler on this machine (CI installs gcc)")
    from fit.io import write_lookup
    from fit.lookup import LookupResolution, build_lookup
    from lpm.saturable import TABLE_B1, flux_linkage, force

    p = TABLE_B1["opener"]
    gap = np.array([0.0, 0.1, 0.5, 1.0, 2.0, 8.0]) * 1e-3
    cur = np.array([0.5, 2, 5, 10, 20, 40.0])
    X, Ic = np.meshgrid(gap, cur, indexing="ij")
    lt = build_lookup("opener", gap, cur, flux_linkage(p, X, Ic), force(p, X, Ic), gap_offset_m=0.1e-3,
                      resolution=LookupResolution(n_gap=21, n_cur=11, n_lam=21, pos_n_cur=11, pos_n_lam=21))
    write_lookup(lt, str(tmp_path))
    uses = {"none": "", "one": "s += fluxdat_opener_force_valve(1e-3, 10.0);",
            "all": "s += fluxdat_opener_force_valve(1e-3, 10.0) + fluxdat_opener_flux_linkage(1e-3, 10.0) "
                   "+ fluxdat_opener_position_gap(10.0, 0.1);"}
    for a, b in itertools.product(uses, repeat=2):
        for n, use in (("a", uses[a]), ("b", uses[b])):
            (tmp_path / f"{n}.c").write_text(f'#include "fluxdat_opener.h"\ndouble f_{n}(void) {{ double s = 0.0; '
                                             f"{use} return s; }}\n")
        (tmp_path / "main.c").write_text("double f_a(void); double f_b(void);\n"
                                         "int main(void) { return (f_a() + f_b()) < 0.0; }\n")
        r = subprocess.run([cc, "-std=c99", "-Wall", "-Wextra", "-Werror", "-I", str(tmp_path), "-o",
                            str(tmp_path / "prog"), str(tmp_path / "main.c"), str(tmp_path / "a.c"),
                            str(tmp_path / "b.c"), "-lm"], capture_output=True, text=True)
        assert r.returncode == 0, (a, b, r.stderr)


@pytest.mark.parametrize("content", ['[1, 2]', '{"tables": "x"}', '{"tables": {"inputs": 3, "outputs": []}}',
                                     '{"fit": {"inputs": "abc", "outputs": "out"}}', '{"fit": {"inputs": "a"}}'])
def test_a_stage_record_of_the_wrong_shape_is_dropped_and_the_stage_runs_again(tmp_path, content):
    import json

    from clapper_cli.stages import Stages

    (tmp_path / ".stages.json").write_text(content)
    st = Stages(str(tmp_path))
    assert st.done == {} and not st.is_current("tables", "abc") and not st.is_current("fit", "abc")
    ran = []
    rec, _ = st.run("fit", "abc", lambda: (ran.append(1) or [], {"ok": float("nan")}, None))
    assert ran and rec["info"]["ok"] != rec["info"]["ok"]  # computed again; NaN in memory ...
    again = Stages(str(tmp_path))  # ... and null on disk, with its reason
    assert again.done["fit"]["info"]["ok"] is None and again.is_current("fit", "abc")
    assert json.loads((tmp_path / ".stages.json").read_text())["non_finite"] == {"fit.info.ok": "nan"}
