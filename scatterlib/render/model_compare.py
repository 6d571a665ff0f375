"""The model integrator against a Monte-Carlo ground truth (``scatterlib model render-compare``,
benchmarks/compare_model.py): error measures, the comparison of one scene, its figures.

* :func:`compare_scene`: per method (the lobe fields SG and DE, diffusion and Grosjean, gathered
  along the camera rays, and read at the camera (gather point) where the camera is inside the
  medium; the once-scattered light alone) the
  relative RMS pixel error against a long light-tracer render (ground truth, its noise
  subtracted), the error of the radial profile around the image of the beam's entry point, the
  render time, and the light tracer's time to reach each method's error (its error, measured at
  two render times against the ground truth, falls as 1/sqrt(time)). Green channel (the media
  of the example scenes are grey). :func:`comparison_figures` draws them side by side.

* :func:`relative_rms`: sqrt( (mean (M - G)^2 - mean err_G^2) / mean G^2 ) over the pixels
  with signal (G above ``floor`` x max G and above 3 err_G): the ground truth's own noise is
  subtracted (:func:`scatterlib.render.compare.rms_error`), and also returned on its own.
* :func:`radial_profile`: the mean over annuli of image radius around a pixel position (the
  halo's radial profile) and :func:`profile_error`, the RMS of M/G - 1 over the annuli where
  the ground truth's profile is known to 10 %.
* :func:`time_to_error`: the light tracer's error falls as c / sqrt(time); c from renders at
  two times, and the time at which it would reach a given error.
"""

from __future__ import annotations

import math

import numpy as np

from scatterlib.render.compare import rms_error


def signal_mask(gt: np.ndarray, gt_err: np.ndarray, floor: float = 1e-3) -> np.ndarray:
    """Pixels with signal: gt > floor * max(gt) and gt > 3 gt_err."""
    return (gt > floor * float(np.max(gt))) & (gt > 3.0 * gt_err)


def relative_rms(model: np.ndarray, gt: np.ndarray, gt_err: np.ndarray, mask: np.ndarray):
    """(relative RMS error with the ground truth's noise subtracted, the ground truth's own
    relative RMS noise) over ``mask``.

    Args:
        model, gt, gt_err: images of one channel (same shape).
        mask: boolean pixels to use (:func:`signal_mask`).

    Returns:
        (error, noise), both relative to the RMS of gt over the mask.
    """
    scale = math.sqrt(float(np.mean(gt[mask] ** 2)))
    err = rms_error(model[mask], gt[mask], gt_err[mask]) / scale
    noise = math.sqrt(float(np.mean(gt_err[mask] ** 2))) / scale
    return err, noise


def radial_profile(img: np.ndarray, centre: tuple[float, float], n_bins: int, r_max: float,
                   err: np.ndarray | None = None):
    """Mean of ``img`` over annuli of pixel radius around ``centre`` (column, row, in pixel
    units, continuous).

    Returns:
        (r centres, profile, profile standard error or None); NaN where an annulus is empty.
    """
    H, W = img.shape
    yy, xx = np.mgrid[0:H, 0:W]
    r = np.hypot(xx + 0.5 - centre[0], yy + 0.5 - centre[1])
    edges = np.linspace(0.0, r_max, n_bins + 1)
    idx = np.digitize(r.ravel(), edges) - 1
    ok = (idx >= 0) & (idx < n_bins)
    cnt = np.bincount(idx[ok], minlength=n_bins).astype(float)
    s = np.bincount(idx[ok], weights=img.ravel()[ok], minlength=n_bins)
    with np.errstate(invalid="ignore", divide="ignore"):
        prof = s / cnt
        perr = None
        if err is not None:
            v = np.bincount(idx[ok], weights=(err.ravel()[ok]) ** 2, minlength=n_bins)
            perr = np.sqrt(v) / cnt
    return 0.5 * (edges[1:] + edges[:-1]), prof, perr


def profile_error(model_prof, gt_prof, gt_perr) -> float:
    """RMS of model/gt - 1 over annuli where gt is known to 10 % (gt_perr < 0.1 gt)."""
    ok = np.isfinite(gt_prof) & (gt_prof > 0) & (gt_perr < 0.1 * gt_prof)
    return float(np.sqrt(np.mean((model_prof[ok] / gt_prof[ok] - 1.0) ** 2)))


def time_to_error(times, errors, target: float):
    """Fit e = c / sqrt(t) to (times, errors) (least squares in e^2 t) and return
    (c, the time to reach ``target``, the exponent measured between the first and last point)."""
    t = np.asarray(times, dtype=float)
    e = np.asarray(errors, dtype=float)
    c = math.sqrt(float(np.mean(e * e * t)))
    slope = float(np.log(e[-1] / e[0]) / np.log(t[-1] / t[0])) if len(t) > 1 else float("nan")
    return c, (c / target) ** 2 if target > 0 else float("inf"), slope


METHODS_ANYWHERE = [("diffusion", {"type": "model", "field": "diffusion", "gather": "ray"}),
                    ("Grosjean", {"type": "model", "field": "grosjean", "gather": "ray"}),
                    ("single", {"type": "model", "field": "single", "gather": "ray"})]
COLUMNS = ["scene", "method", "rel_rms_error", "profile_error", "seconds",
           "light_tracer_seconds_to_same_error", "light_tracer_error_exponent", "gt_noise",
           "gt_seconds", "gt_photons", "pixels"]


def methods_for(scene, lobe_model: str | None):
    """(label, integrator) of every model method for ``scene``: the lobe fields gathered along
    the rays, diffusion, Grosjean, the once-scattered light alone, and the lobe fields,
    diffusion and Grosjean at the camera (gather point) where the camera is inside the medium."""
    lobes = [(f"{f.upper()} (ray)", {"type": "model", "field": f, "gather": "ray",
                                     "model": lobe_model}) for f in ("sg", "de")]
    methods = lobes + list(METHODS_ANYWHERE)
    if scene.container_at(scene.camera.position) is not None:
        points = [(f"{f.upper()} (point)", {"type": "model", "field": f, "gather": "point",
                                            "model": lobe_model}) for f in ("sg", "de")]
        methods = points + methods + [
            ("diffusion (point)", {"type": "model", "field": "diffusion", "gather": "point"}),
            ("Grosjean (point)", {"type": "model", "field": "grosjean", "gather": "point"})]
    return methods


def check_scene(path, lobe_model: str | None) -> None:
    """Parse every method's scene (model readable, medium in the model's range) before any long
    render. Raises ScatterlibError (one line)."""
    sc = load_scene(path, {"type": "light"})
    for _label, integ in methods_for(sc, lobe_model):
        load_scene(path, integ)


def compare_scene(path, lobe_model: str | None, gt_time: float, lt_times, out, say=None):
    """Rows (:data:`COLUMNS`) of every method for the scene file ``path`` and its two figures
    in the folder ``out`` (:func:`comparison_figures`); ``say`` gets progress lines."""
    import time
    from pathlib import Path

    from scatterlib.render import render

    say = say or (lambda _m: None)
    name = Path(path).stem
    sc_lt = load_scene(path, {"type": "light"})
    say(f"{name}: ground truth, light tracer, {gt_time:g} s")
    gt = render(sc_lt, time=gt_time, seed=1)
    G, Ge = gt.image[..., 1], gt.image_err[..., 1]
    mask = signal_mask(G, Ge)
    _e, gt_noise = relative_rms(G, G, Ge, mask)
    say(f"{name}: ground truth {gt.attrs['paths']:.3g} photons in {gt.attrs['seconds']:.0f} s, "
        f"relative RMS noise {gt_noise:.4f} over {int(mask.sum())} pixels")
    lt_err = []
    for i, t in enumerate(lt_times):
        r = render(sc_lt, time=t, seed=10 + i)
        e, _n = relative_rms(r.image[..., 1], G, Ge, mask)
        lt_err.append((r.attrs["seconds"], e))
        say(f"{name}: light tracer {r.attrs['seconds']:.1f} s: error {e:.4f}")
    centre = entry_pixel(sc_lt)
    W, H = sc_lt.camera.resolution
    rmax, nb = 0.5 * min(W, H), 16
    rc, gp, gpe = radial_profile(G, centre, nb, rmax, Ge)
    methods = methods_for(sc_lt, lobe_model)
    rows, images = [], {}
    for label, integ in methods:
        sc = load_scene(path, integ)
        render(sc)                                   # compile / load kernels
        t0 = time.perf_counter()
        r = render(sc)
        sec = time.perf_counter() - t0
        M = r.image[..., 1]
        images[label] = M
        e, _n = relative_rms(M, G, Ge, mask)
        _rc, mp, _ = radial_profile(M, centre, nb, rmax)
        pe = profile_error(mp, gp, gpe)
        _c, t_need, slope = time_to_error([a for a, _ in lt_err], [b for _, b in lt_err], e)
        rows.append({"scene": name, "method": label, "rel_rms_error": e, "profile_error": pe,
                     "seconds": sec, "light_tracer_seconds_to_same_error": t_need,
                     "light_tracer_error_exponent": slope, "gt_noise": gt_noise,
                     "gt_seconds": float(gt.attrs["seconds"]), "gt_photons": float(gt.attrs["paths"]),
                     "pixels": int(mask.sum())})
        say(f"{name}: {label}: error {e:.4f}, profile error {pe:.4f}, {sec:.2f} s; the light "
            f"tracer needs {t_need:.3g} s for it (exponent {slope:.2f})")
    comparison_figures(Path(out), name, G, images, centre, rc, gp, gpe, nb, rmax, sc_lt.unit)
    return rows


def load_scene(path, integrator: dict):
    """The scene file ``path`` with its integrator replaced by ``integrator`` (None values left out).

    Raises:
        ScatterlibError: the file cannot be read or the scene is invalid (one line).
    """
    from pathlib import Path

    import yaml

    from scatterlib.errors import ScatterlibError
    from scatterlib.render import parse_scene

    path = Path(path)
    try:
        d = yaml.safe_load(path.read_text())
    except (OSError, yaml.YAMLError) as exc:
        raise ScatterlibError(f"cannot read scene {path}: {exc}") from None
    d["integrator"] = {k: v for k, v in integrator.items() if v is not None}
    return parse_scene(d, path=str(path), base=path.parent)


def entry_pixel(scene) -> tuple[float, float]:
    """Image position (column, row) of the beam's entry point (or origin inside)."""
    from scatterlib.render.integrators.model import segment_in
    from scatterlib.render.scene import pack

    lt = scene.lights[0]
    pk = pack(scene)
    k = next(s.index for s in scene.shapes if s.is_container)
    t0, _t1, _ins = segment_in(k, *lt.params["origin"], *lt.params["direction"], 1e-7,
                               pk.shp_i, pk.shp_f, pk.tri, pk.bvh_f, pk.bvh_i)
    b = lt.params["origin"] + t0 * lt.params["direction"]
    c = scene.camera
    q = b - c.position
    depth = q @ c.forward
    sx, sy = q @ c.right, q @ c.true_up
    if c.type == "perspective":
        sx, sy = sx / depth, sy / depth
        hw = np.tan(np.radians(c.fov) / 2)
    else:
        hw = c.width / 2
    W, H = c.resolution
    hh = hw * H / W
    return (sx / hw + 1) * 0.5 * W, (1 - sy / hh) * 0.5 * H


def comparison_figures(out, name, G, images, centre, rc, gp, gpe, nb, rmax, unit="mfp"):
    """DIR/NAME_compare.png (ground truth, each method, relative differences) and
    DIR/NAME_profile.png (radial profiles); returns their paths."""
    from matplotlib.colors import LogNorm

    from scatterlib.plotting import pyplot

    plt = pyplot()

    n = len(images)
    fig, ax = plt.subplots(2, n + 1, figsize=(3.2 * (n + 1), 6.4), constrained_layout=True)
    vmax = float(G.max())
    norm = LogNorm(vmin=vmax * 1e-3, vmax=vmax)
    ax[0, 0].imshow(np.clip(G, vmax * 1e-3, None), norm=norm, cmap="magma")
    ax[0, 0].set_title("light tracer (ground truth)")
    ax[1, 0].axis("off")
    for i, (label, M) in enumerate(images.items(), start=1):
        im = ax[0, i].imshow(np.clip(M, vmax * 1e-3, None), norm=norm, cmap="magma")
        ax[0, i].set_title(f"model: {label}")
        with np.errstate(invalid="ignore", divide="ignore"):
            rel = (M - G) / np.where(G > 0, G, np.nan)
        dm = ax[1, i].imshow(rel, vmin=-1, vmax=1, cmap="RdBu_r")
        ax[1, i].set_title(f"({label} - truth) / truth")
    fig.colorbar(im, ax=ax[0, :], shrink=0.8,
                 label=f"radiance [{unit}^-2 sr^-1]\nper unit beam power, green")
    fig.colorbar(dm, ax=ax[1, 1:], shrink=0.8, label="relative difference")
    for a in ax.ravel():
        a.set_xticks([])
        a.set_yticks([])
    fig.savefig(out / f"{name}_compare.png", dpi=110, bbox_inches="tight")
    plt.close(fig)
    fig, a = plt.subplots(figsize=(5.5, 4), constrained_layout=True)
    a.errorbar(rc, gp, yerr=2 * gpe, fmt="k.", label="light tracer (2 sigma)")
    for label, M in images.items():
        _rc, mp, _ = radial_profile(M, centre, nb, rmax)
        a.plot(rc, mp, label=label)
    a.set_yscale("log")
    # down to a decade below the ground truth (the once-scattered light alone falls far lower)
    a.set_ylim(bottom=0.1 * float(np.min(gp[gp > 0])) if np.any(gp > 0) else None)
    a.set_xlabel("image radius from the beam's entry point [pixels]")
    a.set_ylabel(f"mean radiance over the annulus\n[{unit}^-2 sr^-1 per unit beam power, green]")
    a.set_title(name)
    a.legend(fontsize="small", ncol=2)
    fig.savefig(out / f"{name}_profile.png", dpi=110)
    plt.close(fig)
    return [out / f"{name}_compare.png", out / f"{name}_profile.png"]
