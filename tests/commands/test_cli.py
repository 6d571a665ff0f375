"""Command-line behaviour: bad input gives one line naming the problem, exit status 2,
no traceback and no output file; good input writes a file that inspect and xarray read."""

import os
import subprocess
import sys

import pytest

from scatterlib.cli import main

BAD = [
    (["--g", "1.0"], "g"),
    (["--g", "-1.5"], "g"),
    (["--albedo", "1.2"], "albedo"),
    (["--albedo", "-0.1"], "albedo"),
    (["--photons", "0"], "photons"),
    (["--photons", "-5"], "photons"),
    (["--photons", "many"], "photons"),
    (["--scene", "slab"], "scene"),
    (["--backend", "cuda"], "backend"),
    (["--estimator", "magic"], "estimator"),
    (["--frobnicate", "3"], "unrecognized arguments"),
    (["--set", "grid.n_rhoo=3"], "grid.n_rhoo"),
    (["--set", "colour=blue"], "colour"),
    (["--cutoff-radius", "2"], "cutoff_radius"),
]


@pytest.mark.parametrize("extra,word", BAD)
def test_bad_input_one_line_error(tmp_path, capsys, extra, word):
    out = tmp_path / "out.h5"
    status = main(["simulate", "--photons", "100", "-o", str(out), "--quiet", *extra])
    err = capsys.readouterr().err
    assert status == 2
    assert word in err
    assert len(err.strip().splitlines()) == 1, err
    assert "Traceback" not in err
    assert not out.exists()
    assert os.listdir(tmp_path) == []


@pytest.mark.parametrize(
    "argv,line",
    [
        (["frobnicate"], "scatterlib: error: argument COMMAND: invalid choice: 'frobnicate'"),
        (["simulate", "--g"], "scatterlib: error: simulate: argument --g: expected one argument"),
        (["study", "nope"], "scatterlib: error: study: argument STUDY: invalid choice: 'nope'"),
    ],
)
def test_parser_error_names_the_program_once(capsys, argv, line):
    """argparse errors: one line, `scatterlib: error:` once, then the command that refused."""
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith(line), err
    assert err.count("scatterlib") == 1, err
    assert len(err.strip().splitlines()) == 1, err


def test_unwritable_output(tmp_path, capsys):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    if os.access(ro, os.W_OK):  # root ignores permissions: use a missing directory too
        target = tmp_path / "missing" / "out.h5"
    else:
        target = ro / "out.h5"
    status = main(["simulate", "--photons", "100", "-o", str(target), "--quiet"])
    err = capsys.readouterr().err
    assert status == 2 and "cannot write" in err and len(err.strip().splitlines()) == 1
    assert not target.exists()


def test_unknown_scene_in_yaml(tmp_path, capsys):
    cfg = tmp_path / "scene.yaml"
    cfg.write_text("scene: slab\n")
    assert main(["simulate", "--config", str(cfg), "-o", str(tmp_path / "o.h5")]) == 2
    assert "scene" in capsys.readouterr().err


def test_inspect_bad_files(tmp_path, capsys):
    assert main(["inspect", str(tmp_path / "nope.h5")]) == 2
    junk = tmp_path / "junk.h5"
    junk.write_text("not hdf5")
    assert main(["inspect", str(junk)]) == 2
    err = capsys.readouterr().err
    assert "no such file" in err and "not an HDF5 file" in err


def test_simulate_inspect_xarray_roundtrip(tmp_path):
    """Through the installed entry point, in a subprocess, as a user would run it."""
    out = tmp_path / "p.h5"
    cfg = tmp_path / "scene.yaml"
    cfg.write_text("scene: pencil\ng: 0.8\ngrid:\n  n_rho: 5\n  n_z: 8\n  n_theta: 6\n"
                   "  n_phi: 4\n")
    run = subprocess.run([sys.executable, "-m", "scatterlib", "simulate", "--config", str(cfg),
                          "--albedo", "0.7", "--photons", "2e4", "--seed", "3", "-o", str(out)],
                         capture_output=True, text=True, check=True)
    assert "batches" in run.stderr  # progress output
    info = subprocess.run([sys.executable, "-m", "scatterlib", "inspect", str(out)],
                          capture_output=True, text=True, check=True).stdout
    for word in ("pencil", "g = 0.8", "albedo = 0.7", "radiance", "mean_z2", "exact",
                 "absorbed + escaped"):
        assert word in info
    import xarray as xr

    ds = xr.open_dataset(out, engine="h5netcdf")
    assert ds["radiance"].dims == ("rho", "z", "theta", "phi")
    assert ds["radiance"].shape == (5, 8, 6, 4)
    assert ds["fluence"].attrs["units"] == "mfp^-2"
    for name in ("radiance", "fluence", "irradiance_rho", "irradiance_z"):
        assert f"{name}_err" in ds and "long_name" in ds[name].attrs
    for key in ("scene", "g", "albedo", "photons", "seed", "backend", "estimator",
                "software_version", "created_utc", "trace_seconds", "events", "absorbed",
                "mean_z", "mean_z2", "mean_rho2", "mean_r2", "mean_r2_err", "config"):
        assert key in ds.attrs, key
    assert list(ds["rho_edges"].values[[0, -1]]) == [0.0, 1.5]
