"""``scatterlib render``: render a scene file into an HDF5 image (and PNG/EXR to look at)."""

from __future__ import annotations

import sys

from scatterlib.errors import ScatterlibError


def register(sub) -> None:
    p = sub.add_parser("render", help="render a scene file (path/light tracer) to HDF5",
                       description="Render a YAML scene of scattering objects into linear RGB "
                                   "radiance with per-pixel standard errors (HDF5), optionally "
                                   "a tone-mapped sRGB PNG and an OpenEXR. Scene format and "
                                   "conventions: docs/render.md.")
    p.add_argument("scene", help="scene file (YAML)")
    p.add_argument("-o", "--output", required=True, help="output HDF5 file")
    p.add_argument("--png", help="also write a tone-mapped sRGB PNG")
    p.add_argument("--exr", help="also write a linear OpenEXR")
    p.add_argument("--spp", type=int, help="samples per pixel (default: the camera's spp)")
    p.add_argument("--time", type=float, metavar="SECONDS",
                   help="render for this long instead of a fixed spp")
    p.add_argument("--seed", type=int, help="random seed (default: the camera's seed)")
    p.add_argument("--threads", type=int, default=0,
                   help="numba threads, 0 = all cores (a fixed-spp image does not depend on it)")
    p.add_argument("--exposure", type=float, default=0.0, metavar="EV",
                   help="PNG exposure in stops: pixel x 2^EV before the sRGB curve (default 0)")
    p.add_argument("--quiet", action="store_true", help="no progress output")
    p.set_defaults(func=run)


def run(args) -> int:
    from scatterlib.cli import unwind_on_sigterm
    from scatterlib.cli.interrupt import exit_on_interrupt

    unwind_on_sigterm()
    # Until the image is written nothing is on disk: an interrupt while the scene loads, the
    # kernels compile (minutes on first use) or the render runs ends the process at once.
    with exit_on_interrupt():
        img = _render(args)
    from scatterlib.render import write_exr, write_h5, write_png

    write_h5(args.output, img)
    if args.png:
        write_png(args.png, img, args.exposure)
    if args.exr:
        write_exr(args.exr, img)
    if not args.quiet:
        a = img.attrs
        print(f"render: wrote {args.output} ({a['spp']} spp in {a['seconds']:.1f} s, "
              f"{a['paths_per_second']:.3g} paths/s)", file=sys.stderr)
    return 0


def _render(args):
    """Check the options and outputs, load the scene, compile the kernels, render."""
    from scatterlib.io import check_writable
    from scatterlib.render import load_scene, render

    if args.spp is not None and args.spp < 2:
        raise ScatterlibError(f"--spp must be >= 2 (errors come from independent batches), "
                              f"got {args.spp}")
    if args.time is not None and not args.time > 0:
        raise ScatterlibError(f"--time must be > 0 seconds, got {args.time}")
    if args.threads < 0:
        raise ScatterlibError(f"--threads must be >= 0, got {args.threads}")
    outs = [args.output] + [x for x in (args.png, args.exr) if x]
    if len(set(outs)) != len(outs):
        raise ScatterlibError("the output files must differ")
    for o in outs:
        check_writable(o)
    if args.exr:
        try:
            import OpenEXR  # noqa: F401
        except ImportError:
            raise ScatterlibError("--exr needs the OpenEXR package: pip install openexr") from None
    scene = load_scene(args.scene)
    from scatterlib.render.driver import warm_kernels

    warm_kernels(scene)        # numba compiles on first use
    if not args.quiet:
        W, H = scene.camera.resolution
        what = f"{args.time:g} s" if args.time else f"{args.spp or scene.camera.spp} spp"
        meth = sorted(set(scene.assignment.values()))
        print(f"render: {args.scene}: {W}x{H} pixels, {what}, integrator "
              f"{scene.integrator.type} ({' + '.join(meth)} tracer)", file=sys.stderr)
    return render(scene, spp=args.spp, time=args.time, threads=args.threads, seed=args.seed,
                  progress=not args.quiet)
